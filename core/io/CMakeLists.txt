# Mesh and motion I/O: file formats in and out of rigless::Mesh, validation of
# untrusted meshes, BVH motion capture.
target_sources(rigless_core PRIVATE mesh_io.cc validate.cc bvh.cc bvh_body.cc gltf_writer.cc read_file.cc
  skinned_export.cc asset_info.cc)

# Character loading (glTF/assimp) is a separate piece of work; it joins the
# library as soon as its files exist so that its owner need not edit this list.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/character.cc)
  target_sources(rigless_core PRIVATE character.cc)
endif()

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(mesh_io_test SOURCES mesh_io_test.cc LIBS rigless_core GTest::gmock)
  rigless_add_test(validate_test SOURCES validate_test.cc LIBS rigless_core GTest::gmock)
  rigless_add_test(bvh_test SOURCES bvh_test.cc LIBS rigless_core GTest::gmock)
  rigless_add_test(gltf_writer_test SOURCES gltf_writer_test.cc LIBS rigless_core GTest::gmock assimp::assimp
                   nlohmann_json::nlohmann_json)
  rigless_add_test(skinned_export_test SOURCES skinned_export_test.cc LIBS rigless_core GTest::gmock
                   nlohmann_json::nlohmann_json)
  rigless_add_test(bvh_body_test SOURCES bvh_body_test.cc LIBS rigless_core GTest::gmock)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/character_test.cc)
    rigless_add_test(character_test SOURCES character_test.cc LIBS rigless_core GTest::gmock)
  endif()
endif()
