# C++ inference against PyTorch: goldens are generated at test time (fixture), then compared.
set(parity_dir ${CMAKE_CURRENT_BINARY_DIR}/goldens)
add_test(NAME parity_generate_goldens
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/generate_goldens.py
                 --repo ${CMAKE_SOURCE_DIR} --out-dir ${parity_dir}
                 --shared-default ${RIGLESS_SHARED_DIR})
set_tests_properties(parity_generate_goldens PROPERTIES FIXTURES_SETUP parity_goldens TIMEOUT 300)

add_executable(parity_test parity_test.cc)
target_link_libraries(parity_test PRIVATE rigless_model rigless_io rigless_testing nlohmann_json::nlohmann_json
                      GTest::gtest GTest::gtest_main)
rigless_target_warnings(parity_test)
add_test(NAME parity_test COMMAND parity_test)
set_tests_properties(parity_test PROPERTIES FIXTURES_REQUIRED parity_goldens TIMEOUT 300
                     ENVIRONMENT "RIGLESS_PARITY_DIR=${parity_dir};RIGLESS_REPO=${CMAKE_SOURCE_DIR}")
