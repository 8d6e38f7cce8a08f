# rigless_core: geometry, I/O, codec, articulation model, network inference, metrics.
# No gRPC, protobuf or prometheus here (docs/ARCHITECTURE.md): the link line below is the proof.
add_library(rigless_core STATIC base/version.cc)
target_include_directories(rigless_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}>
  $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:include/rigless>)
target_link_libraries(rigless_core
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format Threads::Threads
  PRIVATE draco::draco OpenMeshCore OpenMeshTools assimp::assimp rigless_stb nlohmann_json::nlohmann_json)
rigless_target_warnings(rigless_core)

# Each module folder adds its sources to rigless_core and its tests beside them.
file(GLOB module_lists RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
foreach(list ${module_lists})
  get_filename_component(module ${list} DIRECTORY)
  add_subdirectory(${module})
endforeach()
