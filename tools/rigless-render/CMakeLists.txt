# rigless-render: contact sheets of meshes, clip frame strips and evaluation cases (docs/rendering.md).
add_executable(rigless-render main.cc)
target_link_libraries(rigless-render PRIVATE rigless_eval rigless_render rigless_cli)
rigless_target_warnings(rigless-render)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(rigless_render_tool_test SOURCES rigless_render_tool_test.cc LIBS rigless_eval rigless_stb)
  target_compile_definitions(rigless_render_tool_test PRIVATE
    RIGLESS_RENDER_BIN="$<TARGET_FILE:rigless-render>")
  add_dependencies(rigless_render_tool_test rigless-render)
endif()
