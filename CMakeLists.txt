cmake_minimum_required(VERSION 3.25)
project(rigless VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(RIGLESS_WERROR "Treat compiler warnings as errors (CI turns this on)" OFF)
option(RIGLESS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RIGLESS_BUILD_TESTS "Build unit and end-to-end tests" ON)
option(RIGLESS_BUILD_PYTHON "Build the pybind11 module used by training/" ON)
set(RIGLESS_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH
    "Folder with the shared assets/ and eval/ (read-only; overridable at run time by RIGLESS_SHARED)")

include(cmake/RiglessWarnings.cmake)

# The one source of the version: CMake's project version, turned into a header.
configure_file(core/base/version_generated.h.in ${CMAKE_BINARY_DIR}/generated/core/base/version_generated.h @ONLY)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED CONFIG)
find_package(Threads REQUIRED)
include(cmake/FindRiglessDeps.cmake)

if(RIGLESS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

if(RIGLESS_BUILD_TESTS)
  add_subdirectory(tests/testing)
endif()
add_subdirectory(core)
add_subdirectory(tools)
if(RIGLESS_BUILD_PYTHON)
  if(EXISTS ${CMAKE_SOURCE_DIR}/training/native/CMakeLists.txt)
    add_subdirectory(training/native)
  endif()
endif()
if(RIGLESS_BUILD_TESTS)
  add_subdirectory(tests)
endif()
