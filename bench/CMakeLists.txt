# Benchmarks (bench/run drives them; see BENCHMARKS.md).
add_executable(rigless_frame_bench frame_bench.cc ${CMAKE_SOURCE_DIR}/tests/testing/test_meshes.cc)
target_include_directories(rigless_frame_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(rigless_frame_bench PRIVATE rigless_core)
rigless_target_warnings(rigless_frame_bench)
