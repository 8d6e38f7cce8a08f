# rigless_io: file formats in and out of rigless::Mesh (OpenMesh for OBJ/OFF/PLY/STL,
# assimp for skinned characters and the DCC formats), BVH motion capture, glTF and
# skinned-asset writers. The optional part of the installed package (rigless::io): only
# programs that read or write files need assimp and OpenMesh.
add_library(rigless_io STATIC mesh_io.cc bvh.cc bvh_body.cc gltf_writer.cc skinned_export.cc
  asset_info.cc character.cc)
target_link_libraries(rigless_io PUBLIC rigless_geometry rigless_skinning
  PRIVATE OpenMeshCore OpenMeshTools assimp::assimp nlohmann_json::nlohmann_json)
rigless_target_warnings(rigless_io)

rigless_add_test(mesh_io_test SOURCES mesh_io_test.cc LIBS rigless_io GTest::gmock)
rigless_add_test(bvh_test SOURCES bvh_test.cc LIBS rigless_io GTest::gmock)
rigless_add_test(gltf_writer_test SOURCES gltf_writer_test.cc LIBS rigless_io GTest::gmock assimp::assimp
                 nlohmann_json::nlohmann_json)
rigless_add_test(skinned_export_test SOURCES skinned_export_test.cc LIBS rigless_io GTest::gmock
                 nlohmann_json::nlohmann_json)
rigless_add_test(bvh_body_test SOURCES bvh_body_test.cc LIBS rigless_io GTest::gmock)
rigless_add_test(character_test SOURCES character_test.cc LIBS rigless_io GTest::gmock)
