# Draco compression of rest meshes (upload format, content addressing), SHA-256
# content ids, and the per-frame wire format of posed vertex positions.
target_sources(rigless_core PRIVATE draco_codec.cc content_hash.cc frame_codec.cc)
# OpenSSL's libcrypto for SHA-256, zlib for deflated frames; neither appears in
# rigless_core's headers, so both stay private.
target_link_libraries(rigless_core PRIVATE OpenSSL::Crypto ZLIB::ZLIB)

if(RIGLESS_BUILD_TESTS)
  # The test builds Draco point clouds itself to feed the decoder the wrong geometry type.
  rigless_add_test(draco_codec_test SOURCES draco_codec_test.cc LIBS rigless_core draco::draco)
  rigless_add_test(content_hash_test SOURCES content_hash_test.cc LIBS rigless_core)
  # The test deflates forged frames itself (zip bombs, trailing data).
  rigless_add_test(frame_codec_test SOURCES frame_codec_test.cc LIBS rigless_core ZLIB::ZLIB)
endif()
