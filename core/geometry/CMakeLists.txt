# rigless_geometry: the Mesh type (header only), validation of untrusted meshes,
# nearest-triangle queries. Eigen and abseil only: the client package is built on it.
add_library(rigless_geometry STATIC triangle_grid.cc validate.cc)
target_link_libraries(rigless_geometry PUBLIC rigless_base)
rigless_target_warnings(rigless_geometry)

rigless_add_test(triangle_grid_test SOURCES triangle_grid_test.cc LIBS rigless_geometry)
rigless_add_test(validate_test SOURCES validate_test.cc LIBS rigless_geometry GTest::gmock)
