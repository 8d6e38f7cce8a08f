# rigless_native: the Python bindings training/ uses for loading, posing and preprocessing, so
# that training sees exactly the meshes serving sees (docs/training-data.md).
# Training runs on Debian's interpreter (it has torch and numpy); another python3 first on PATH
# would give a module that interpreter cannot import.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(rigless_native MODULE rigless_native.cc)
target_link_libraries(rigless_native PRIVATE rigless_io rigless_preprocess rigless_skinning)
rigless_target_warnings(rigless_native)
