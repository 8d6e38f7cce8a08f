add_library(rigless_testing STATIC shared_assets.cc test_meshes.cc run_tool.cc)
target_include_directories(rigless_testing PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(rigless_testing PRIVATE
  RIGLESS_SHARED_DIR="${RIGLESS_SHARED_DIR}" RIGLESS_REPO_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(rigless_testing PUBLIC GTest::gtest Eigen3::Eigen)
rigless_target_warnings(rigless_testing)

rigless_add_test(test_meshes_test SOURCES test_meshes_test.cc)
