# rsp_proto: the generated messages and gRPC stubs of proto/rsp/v1/rsp.proto.
# Generated headers are included as "proto/rsp/v1/rsp.pb.h" (rooted at the repo, like the rest).
# protoc names the file rsp/v1/rsp.proto (its path below proto/), so the generated code goes to
# generated/proto/ and both folders are on the include path.
set(RSP_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${RSP_GENERATED_DIR}/proto)

add_library(rsp_proto rsp/v1/rsp.proto)
target_include_directories(rsp_proto PUBLIC ${RSP_GENERATED_DIR} ${RSP_GENERATED_DIR}/proto)
target_link_libraries(rsp_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
protobuf_generate(TARGET rsp_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${RSP_GENERATED_DIR}/proto)
protobuf_generate(TARGET rsp_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${RSP_GENERATED_DIR}/proto)
