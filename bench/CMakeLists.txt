# Benchmarks (bench/run drives them; see BENCHMARKS.md).
add_executable(rigless_frame_bench frame_bench.cc ${CMAKE_SOURCE_DIR}/tests/testing/test_meshes.cc)
target_include_directories(rigless_frame_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(rigless_frame_bench PRIVATE rigless_retarget rigless_codec rigless_io rigless_cli)
rigless_target_warnings(rigless_frame_bench)

# rigless_load: concurrent streams against a server or proxy (bench/load/run.py, tests/deploy).
add_executable(rigless_load load_bench.cc ${CMAKE_SOURCE_DIR}/tests/testing/test_meshes.cc)
target_link_libraries(rigless_load PRIVATE rigless_tool_common)
rigless_target_warnings(rigless_load)

# Eigen sgemm reference with the project's flags and with -march=native (bench/gemm_peak.cc).
add_executable(rigless_gemm_peak gemm_peak.cc)
target_link_libraries(rigless_gemm_peak PRIVATE Eigen3::Eigen rigless_cli)
rigless_target_warnings(rigless_gemm_peak)
add_executable(rigless_gemm_peak_native gemm_peak.cc)
target_link_libraries(rigless_gemm_peak_native PRIVATE Eigen3::Eigen rigless_cli)
rigless_target_warnings(rigless_gemm_peak_native)
# GCC 12 warns falsely inside its own AVX-512 intrinsics headers (-Wmaybe-uninitialized).
target_compile_options(rigless_gemm_peak_native PRIVATE -march=native
                       $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
