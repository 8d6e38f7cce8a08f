# Warning flags for rigless' own targets (never for third-party code).
function(rigless_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-sign-compare)
  if(RIGLESS_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

if(RIGLESS_SANITIZE)
  # GCC 12 raises false -Wmaybe-uninitialized in OpenMesh headers under sanitizers.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
                      -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=address,undefined)
endif()

# A unit test beside its code: rigless_add_test(name SOURCES a_test.cc LIBS rigless_core)
function(rigless_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} rigless_testing GTest::gtest GTest::gmock GTest::gtest_main)
  rigless_target_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "RIGLESS_REPO=${CMAKE_SOURCE_DIR}")
endfunction()
