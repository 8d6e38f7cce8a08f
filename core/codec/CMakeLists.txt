# Draco compression of rest meshes (upload format, content addressing).
target_sources(rigless_core PRIVATE draco_codec.cc)

if(RIGLESS_BUILD_TESTS)
  # The test builds Draco point clouds itself to feed the decoder the wrong geometry type.
  rigless_add_test(draco_codec_test SOURCES draco_codec_test.cc LIBS rigless_core draco::draco)
endif()
