# rigless_base: status macros, the matrix types, the version, reading small files. Every
# core target links it and gets the repo-rooted include path from it.
add_library(rigless_base STATIC version.cc read_file.cc)
target_include_directories(rigless_base PUBLIC
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}>
  $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:include/rigless>)
target_link_libraries(rigless_base
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format
         absl::synchronization Threads::Threads)
rigless_target_warnings(rigless_base)
