# Warning flags for rigless' own targets (never for third-party code).
function(rigless_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-sign-compare)
  # clang (the asan preset) checks the locks: absl::Mutex members are ABSL_GUARDED_BY the
  # mutex that protects them, and a function that touches them unlocked does not compile.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    target_compile_options(${target} PRIVATE -Wthread-safety)
  endif()
  if(RIGLESS_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

if((RIGLESS_SANITIZE AND RIGLESS_TSAN) OR (RIGLESS_TSAN AND RIGLESS_FUZZ))
  message(FATAL_ERROR "RIGLESS_TSAN cannot be combined with RIGLESS_SANITIZE or RIGLESS_FUZZ (ASan)")
endif()

if(RIGLESS_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=thread)
endif()

if(RIGLESS_FUZZ)
  # The asan preset (clang): ASan + UBSan, and every library coverage-instrumented for
  # libFuzzer (fuzzer-no-link), so one build serves the unit tests and the fuzzers; only the
  # fuzz targets link libFuzzer's main (-fsanitize=fuzzer, see fuzz/CMakeLists.txt). The
  # instrumentation's callbacks are no-ops in the other executables (sanitizer runtime).
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RIGLESS_FUZZ needs clang (libFuzzer): use the asan preset")
  endif()
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
elseif(RIGLESS_SANITIZE)
  # ASan + UBSan without libFuzzer (any compiler, e.g. a gcc build by hand).
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 raises false -Wmaybe-uninitialized in OpenMesh headers under sanitizers.
    add_compile_options(-Wno-maybe-uninitialized)
  endif()
  add_link_options(-fsanitize=address,undefined)
endif()

# A unit test beside its code: rigless_add_test(name SOURCES a_test.cc LIBS rigless_geometry).
# Nothing when tests are off (RIGLESS_BUILD_TESTS=OFF).
function(rigless_add_test name)
  if(NOT RIGLESS_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} rigless_testing GTest::gtest GTest::gmock GTest::gtest_main)
  rigless_target_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "RIGLESS_REPO=${CMAKE_SOURCE_DIR}")
endfunction()
