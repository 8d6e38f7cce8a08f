# rigless-retarget: in-process pose transfer of a clip onto a character with a model file
# (the README's main job until the service's client CLI takes it over).
add_executable(rigless-retarget main.cc)
target_link_libraries(rigless-retarget PRIVATE rigless_core)
rigless_target_warnings(rigless-retarget)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(rigless_retarget_tool_test SOURCES rigless_retarget_tool_test.cc LIBS rigless_core)
  target_compile_definitions(rigless_retarget_tool_test PRIVATE
    RIGLESS_RETARGET_BIN="$<TARGET_FILE:rigless-retarget>")
  add_dependencies(rigless_retarget_tool_test rigless-retarget)
endif()
