# rigless: the command line (retarget, skinning, serve, health, info). What it shares with
# the load benchmark (bench/load_bench.cc): reaching a server and loading a source motion.
add_library(rigless_tool_common STATIC common.cc)
target_link_libraries(rigless_tool_common PUBLIC rigless_client rigless_server rigless_io rigless_cli)
rigless_target_warnings(rigless_tool_common)

add_executable(rigless main.cc)
target_link_libraries(rigless PRIVATE rigless_tool_common rigless_render)
rigless_target_warnings(rigless)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(rigless_cli_test SOURCES rigless_cli_test.cc LIBS rigless_io)
  target_compile_definitions(rigless_cli_test PRIVATE RIGLESS_CLI_BIN="$<TARGET_FILE:rigless>")
  add_dependencies(rigless_cli_test rigless)
endif()
