# Geometry: the Mesh type (header only), nearest-triangle queries, proxy meshes.
target_sources(rigless_core PRIVATE triangle_grid.cc proxy.cc)
# meshopt_simplify decimates the proxy (proxy.cc); libmeshoptimizer-dev.
target_link_libraries(rigless_core PRIVATE meshoptimizer::meshoptimizer)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(triangle_grid_test SOURCES triangle_grid_test.cc LIBS rigless_core)
  rigless_add_test(proxy_test SOURCES proxy_test.cc LIBS rigless_core)
endif()
