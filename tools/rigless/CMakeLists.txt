# rigless: the command line (retarget, skinning, serve, health, info).
add_executable(rigless main.cc)
target_link_libraries(rigless PRIVATE rigless_client rigless_server rigless_io rigless_render)
rigless_target_warnings(rigless)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(rigless_cli_test SOURCES rigless_cli_test.cc LIBS rigless_io)
  target_compile_definitions(rigless_cli_test PRIVATE RIGLESS_CLI_BIN="$<TARGET_FILE:rigless>")
  add_dependencies(rigless_cli_test rigless)
endif()
