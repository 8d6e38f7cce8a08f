# rigless_wire: rigless.v1 messages <-> core types, shared by server/ and client/ (skinning:
# the transforms stream poses the target on the client with the server's LBS kernel).
add_library(rigless_wire STATIC wire.cc)
target_link_libraries(rigless_wire PUBLIC rigless_codec rigless_skinning rigless_proto)
rigless_target_warnings(rigless_wire)
if(RIGLESS_BUILD_TESTS)
  rigless_add_test(wire_test SOURCES wire_test.cc LIBS rigless_wire)
endif()
