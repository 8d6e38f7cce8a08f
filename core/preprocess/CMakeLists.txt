# rigless_preprocess: what serving and training both do to a mesh before the network sees
# it: normalisation, normals, the vertex graph, features, and proxy meshes (meshoptimizer
# then OpenMesh decimation, docs/proxy.md).
add_library(rigless_preprocess STATIC normalize.cc normals.cc graph.cc features.cc proxy.cc)
target_link_libraries(rigless_preprocess PUBLIC rigless_geometry
  PRIVATE OpenMeshCore OpenMeshTools meshoptimizer::meshoptimizer)
rigless_target_warnings(rigless_preprocess)

rigless_add_test(normalize_test SOURCES normalize_test.cc LIBS rigless_preprocess)
rigless_add_test(normals_test SOURCES normals_test.cc LIBS rigless_preprocess)
rigless_add_test(graph_test SOURCES graph_test.cc LIBS rigless_preprocess)
rigless_add_test(features_test SOURCES features_test.cc LIBS rigless_preprocess rigless_io rigless_skinning)
rigless_add_test(proxy_test SOURCES proxy_test.cc LIBS rigless_preprocess rigless_io rigless_skinning)
