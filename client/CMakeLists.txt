# rigless_client: the C++ client library (installable: find_package(rigless) gives
# rigless::client), over rigless_proto, gRPC and core's mesh helpers.
add_library(rigless_client STATIC client.cc)
target_link_libraries(rigless_client PUBLIC rigless_codec rigless_proto rigless_wire gRPC::grpc++)
rigless_target_warnings(rigless_client)
