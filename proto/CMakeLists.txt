# rigless_proto: generated C++ of proto/ (messages and gRPC stubs), nothing else.
set(proto_files
  ${CMAKE_CURRENT_SOURCE_DIR}/rigless/v1/rigless.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/google/rpc/status.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)
set(generated_dir ${CMAKE_BINARY_DIR}/generated)
set(generated_sources)
foreach(proto ${proto_files})
  file(RELATIVE_PATH relative ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${relative})
  set(outputs ${generated_dir}/${stem}.pb.cc ${generated_dir}/${stem}.pb.h
              ${generated_dir}/${stem}.grpc.pb.cc ${generated_dir}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${generated_dir} --grpc_out=${generated_dir}
      --plugin=protoc-gen-grpc=${RIGLESS_GRPC_CPP_PLUGIN}
      ${proto}
    DEPENDS ${proto}
    COMMENT "protoc ${relative}")
  list(APPEND generated_sources ${generated_dir}/${stem}.pb.cc ${generated_dir}/${stem}.grpc.pb.cc)
endforeach()

add_library(rigless_proto STATIC ${generated_sources})
# Generated headers are included as "rigless/v1/rigless.pb.h" and "google/rpc/status.pb.h".
target_include_directories(rigless_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${generated_dir}>
  $<INSTALL_INTERFACE:include/rigless>)
target_link_libraries(rigless_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
