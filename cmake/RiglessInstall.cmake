# `cmake --install` puts the client library where find_package(rigless) finds it:
#   <prefix>/bin/{rigless,rigless-server}
#   <prefix>/include/rigless/...          headers of the installed targets and generated protos
#   <prefix>/lib/librigless_*.a           static libraries
#   <prefix>/lib/cmake/rigless/           riglessConfig.cmake
# Two parts (docs/architecture.md, "The installed package"):
#   rigless::client  always: the client and what it uses (base, geometry, codec, wire,
#                    proto, and skinning with its simd kernels: the transforms stream's
#                    LBS); needs Eigen, abseil, Draco, OpenSSL, zlib, protobuf, gRPC.
#   rigless::io      find_package(rigless COMPONENTS io): file loading and writing, which
#                    needs assimp and OpenMesh besides.
# examples/client_consumer is a project built against an installed tree
# (scripts/test-client-package, with assimp's and OpenMesh's CMake configs hidden).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(rigless_client_targets rigless_base rigless_geometry rigless_codec rigless_simd
    rigless_skinning rigless_proto rigless_wire rigless_client)
set(rigless_io_targets rigless_io)
foreach(target ${rigless_client_targets} ${rigless_io_targets})
  string(REGEX REPLACE "^rigless_" "" name ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
endforeach()

install(TARGETS ${rigless_client_targets} EXPORT riglessTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION include/rigless)
install(TARGETS ${rigless_io_targets} EXPORT riglessIoTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION include/rigless)
install(TARGETS rigless rigless-server RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
foreach(folder core/base core/geometry core/codec core/simd core/skinning core/io client wire)
  install(DIRECTORY ${CMAKE_SOURCE_DIR}/${folder}/ DESTINATION include/rigless/${folder}
    FILES_MATCHING PATTERN "*.h" PATTERN "internal" EXCLUDE)
endforeach()
install(DIRECTORY ${CMAKE_BINARY_DIR}/generated/ DESTINATION include/rigless
  FILES_MATCHING PATTERN "*.h")
install(FILES ${CMAKE_SOURCE_DIR}/models/default/model.safetensors
  DESTINATION ${CMAKE_INSTALL_DATADIR}/rigless/models/default)

install(EXPORT riglessTargets NAMESPACE rigless:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
install(EXPORT riglessIoTargets NAMESPACE rigless:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/riglessConfig.cmake.in
  ${CMAKE_BINARY_DIR}/riglessConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/riglessConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/riglessConfig.cmake ${CMAKE_BINARY_DIR}/riglessConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
