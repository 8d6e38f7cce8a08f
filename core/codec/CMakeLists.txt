# rigless_codec: Draco compression of rest meshes (upload format, content addressing),
# SHA-256 content ids, and the per-frame wire format of posed vertex positions.
add_library(rigless_codec STATIC draco_codec.cc content_hash.cc frame_codec.cc)
target_link_libraries(rigless_codec PUBLIC rigless_geometry
  PRIVATE draco::draco OpenSSL::Crypto ZLIB::ZLIB)
rigless_target_warnings(rigless_codec)

# The Draco test builds point clouds itself to feed the decoder the wrong geometry type,
# and reads the shared assets (io); the frame test deflates forged frames itself.
rigless_add_test(draco_codec_test SOURCES draco_codec_test.cc LIBS rigless_codec rigless_io draco::draco)
rigless_add_test(content_hash_test SOURCES content_hash_test.cc LIBS rigless_codec)
rigless_add_test(frame_codec_test SOURCES frame_codec_test.cc LIBS rigless_codec ZLIB::ZLIB)
