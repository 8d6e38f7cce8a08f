# The `rigless` Python package (docs/python.md): _rigless, a pybind11 binding of the client
# library (client/client.h) and of core's file loading and skinned export, plus the pure
# Python modules around it. The build lays it out as a package in build/<preset>/python
# (PYTHONPATH=build/release/python imports it from there); `cmake --install` puts it into
# Debian's python3 (dist-packages), where Debian's Blender 3.4 (the same Python 3.11) imports
# it too, and the Blender add-on's zip (python/blender) into share/rigless/blender.
#
# Built like training/native: Debian's interpreter and pybind11-dev.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(pybind11 CONFIG REQUIRED)

include(GNUInstallDirs)
set(package_dir ${CMAKE_CURRENT_BINARY_DIR}/rigless)
pybind11_add_module(rigless_python MODULE _rigless.cc)
set_target_properties(rigless_python PROPERTIES OUTPUT_NAME _rigless
  LIBRARY_OUTPUT_DIRECTORY ${package_dir})
# Only the client library's public API and core's loaders (rigless_io, rigless_skinning).
target_link_libraries(rigless_python PRIVATE rigless_client rigless_io rigless_skinning)
rigless_target_warnings(rigless_python)

# The pure-Python part, copied beside the module (configure_file re-runs when they change).
set(rigless_python_sources __init__.py errors.py server.py _rigless.pyi py.typed)
foreach(file ${rigless_python_sources})
  configure_file(rigless/${file} ${package_dir}/${file} COPYONLY)
endforeach()
# Where `rigless serve` is: the build tree's binary here, found beside the prefix when installed.
set(RIGLESS_PY_BUILD_BINARY "${CMAKE_BINARY_DIR}/tools/rigless/rigless")
configure_file(rigless/_build_info.py.in ${package_dir}/_build_info.py @ONLY)
set(RIGLESS_PY_BUILD_BINARY "")
configure_file(rigless/_build_info.py.in ${CMAKE_CURRENT_BINARY_DIR}/install/_build_info.py @ONLY)

# The Blender add-on, a zip to install from Blender's preferences.
set(addon_zip ${CMAKE_CURRENT_BINARY_DIR}/rigless_blender.zip)
file(GLOB addon_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/blender/rigless_blender/*.py)
add_custom_command(OUTPUT ${addon_zip}
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/blender/build-addon --out ${addon_zip}
  DEPENDS ${addon_sources} ${CMAKE_CURRENT_SOURCE_DIR}/blender/build-addon
  COMMENT "Blender add-on rigless_blender.zip")
add_custom_target(rigless_blender_addon ALL DEPENDS ${addon_zip})

# Debian's python3 reads /usr/lib/python3/dist-packages for prefix /usr and
# <prefix>/lib/python3.X/dist-packages for others (/usr/local: the default prefix).
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(default_python_dir lib/python3/dist-packages)
else()
  set(default_python_dir lib/python3.${Python3_VERSION_MINOR}/dist-packages)
endif()
set(RIGLESS_PYTHON_INSTALL_DIR ${default_python_dir} CACHE STRING
    "Where `cmake --install` puts the rigless Python package (relative to the prefix)")
install(TARGETS rigless_python LIBRARY DESTINATION ${RIGLESS_PYTHON_INSTALL_DIR}/rigless)
list(TRANSFORM rigless_python_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/rigless/)
install(FILES ${rigless_python_sources} ${CMAKE_CURRENT_BINARY_DIR}/install/_build_info.py
  DESTINATION ${RIGLESS_PYTHON_INSTALL_DIR}/rigless)
install(FILES ${addon_zip} DESTINATION ${CMAKE_INSTALL_DATADIR}/rigless/blender)
