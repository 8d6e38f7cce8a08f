# Third-party libraries of the core/ targets, all from Debian 12 packages (scripts/install-deps).
find_package(draco REQUIRED CONFIG)
find_package(OpenMesh REQUIRED CONFIG)
find_package(meshoptimizer REQUIRED CONFIG)
find_package(assimp REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)
# libcrypto (SHA-256 content ids) and zlib (deflated frames): libssl-dev, zlib1g-dev.
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)

# Debian's libstb-dev ships headers under /usr/include/stb and a compiled libstb.
find_path(STB_INCLUDE_DIR stb_image_write.h PATH_SUFFIXES stb REQUIRED)
find_library(STB_LIBRARY stb REQUIRED)
add_library(rigless_stb INTERFACE)
target_include_directories(rigless_stb SYSTEM INTERFACE ${STB_INCLUDE_DIR})
target_link_libraries(rigless_stb INTERFACE ${STB_LIBRARY})

# The service layers (proto/, server/, client/): gRPC and protobuf from Debian.
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED CONFIG)
find_program(RIGLESS_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
# The server's metrics: prometheus-cpp's registry (core) and pull exposer (prometheus-cpp-dev).
find_package(prometheus-cpp CONFIG REQUIRED)
# Every command line: CLI11 (libcli11-dev, header only).
find_package(CLI11 CONFIG REQUIRED)
