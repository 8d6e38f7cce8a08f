# Fuzz targets (docs/fuzzing.md). Each <name>_fuzzer.cc defines LLVMFuzzerTestOneInput.
#   RIGLESS_FUZZ (the asan preset, clang): rigless_<name>_fuzzer, a libFuzzer binary
#     (-fsanitize=fuzzer), plus rigless_fuzz_seeds (make_seeds.cc) that scripts/fuzz runs
#     to build the seed corpora from the shared assets. With tests, ctest's fuzz_<name>
#     replays fuzz/regressions/<name>/ with the fuzzer itself (-runs=0: every file once).
#   Every other build with tests: rigless_<name>_fuzz_regression, the same source with
#     regression_main.cc, run by ctest on fuzz/regressions/<name>/ (test fuzz_<name>).
set(rigless_fuzz_targets draco weights mesh character bvh frame proto)
set(rigless_fuzz_libs_draco rigless_codec rigless_preprocess)
set(rigless_fuzz_libs_weights rigless_model)
set(rigless_fuzz_libs_mesh rigless_codec rigless_io)
set(rigless_fuzz_libs_character rigless_io)
set(rigless_fuzz_libs_bvh rigless_io)
set(rigless_fuzz_libs_frame rigless_codec)
set(rigless_fuzz_libs_proto rigless_wire rigless_retarget)

if(RIGLESS_FUZZ)
  add_custom_target(rigless_fuzzers)
  foreach(name ${rigless_fuzz_targets})
    add_executable(rigless_${name}_fuzzer ${name}_fuzzer.cc)
    target_link_libraries(rigless_${name}_fuzzer PRIVATE ${rigless_fuzz_libs_${name}})
    target_link_options(rigless_${name}_fuzzer PRIVATE -fsanitize=fuzzer)
    rigless_target_warnings(rigless_${name}_fuzzer)
    add_dependencies(rigless_fuzzers rigless_${name}_fuzzer)
  endforeach()
  add_executable(rigless_fuzz_seeds make_seeds.cc)
  target_link_libraries(rigless_fuzz_seeds PRIVATE rigless_wire rigless_io rigless_cli)
  rigless_target_warnings(rigless_fuzz_seeds)
  add_dependencies(rigless_fuzzers rigless_fuzz_seeds)
  if(RIGLESS_BUILD_TESTS)
    foreach(name ${rigless_fuzz_targets})
      # A folder git does not keep when empty: then only the empty input runs.
      set(dir ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
      if(NOT IS_DIRECTORY ${dir})
        set(dir "")
      endif()
      add_test(NAME fuzz_${name}
               COMMAND rigless_${name}_fuzzer -runs=0 -timeout=60 -rss_limit_mb=2560 ${dir})
      set_tests_properties(fuzz_${name} PROPERTIES ENVIRONMENT
                           "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
    endforeach()
  endif()
elseif(RIGLESS_BUILD_TESTS)
  foreach(name ${rigless_fuzz_targets})
    add_executable(rigless_${name}_fuzz_regression ${name}_fuzzer.cc regression_main.cc)
    target_link_libraries(rigless_${name}_fuzz_regression PRIVATE ${rigless_fuzz_libs_${name}})
    rigless_target_warnings(rigless_${name}_fuzz_regression)
    add_test(NAME fuzz_${name}
             COMMAND rigless_${name}_fuzz_regression ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endforeach()
endif()
