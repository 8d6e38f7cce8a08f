# Preprocessing shared by serving and training: normalisation, normals, vertex graph, features.
target_sources(rigless_core PRIVATE
  normalize.cc
  normals.cc
  graph.cc
  features.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(normalize_test SOURCES normalize_test.cc LIBS rigless_core)
  rigless_add_test(normals_test SOURCES normals_test.cc LIBS rigless_core)
  rigless_add_test(graph_test SOURCES graph_test.cc LIBS rigless_core)
  rigless_add_test(features_test SOURCES features_test.cc LIBS rigless_core)
endif()
