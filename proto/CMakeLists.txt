# rsp_proto: the generated messages and gRPC stubs of proto/rsp/v1/rsp.proto.
# Generated headers are included as "proto/rsp/v1/rsp.pb.h" (rooted at the repo, like the rest).
# protoc names the file rsp/v1/rsp.proto (its path below proto/), so the generated code goes to
# generated/proto/ and both folders are on the include path.
set(RSP_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${RSP_GENERATED_DIR}/proto)

# One library of messages and stubs per proto file.
function(rsp_proto_library target proto)
  add_library(${target} ${proto})
  target_include_directories(${target} PUBLIC ${RSP_GENERATED_DIR} ${RSP_GENERATED_DIR}/proto)
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf gRPC::grpc++)
  protobuf_generate(TARGET ${target} LANGUAGE cpp
    IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
    PROTOC_OUT_DIR ${RSP_GENERATED_DIR}/proto)
  protobuf_generate(TARGET ${target} LANGUAGE grpc
    GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
    PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
    IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
    PROTOC_OUT_DIR ${RSP_GENERATED_DIR}/proto)
endfunction()

rsp_proto_library(rsp_proto rsp/v1/rsp.proto)
# The standard grpc.health.v1 client stubs (for rsp-health and the container health check).
rsp_proto_library(rsp_health_proto grpc/health/v1/health.proto)
# What rsp-server keeps in its data directory (server/storage).
rsp_proto_library(rsp_storage_proto rsp/storage/v1/storage.proto)
target_link_libraries(rsp_storage_proto PUBLIC rsp_proto)

# rsp_proto_conversion: rsp.v1 <-> core (messages, configs, config files). Depends on core and
# the generated code only: what clients, the bridge, the benchmarks and the server share.
add_library(rsp_proto_conversion
  config_file.cc
  config_aliases.cc
  config_options.cc
  conversion.cc
  map_file.cc
  team_config.cc
)
target_link_libraries(rsp_proto_conversion PUBLIC rsp_proto rsp_core rsp_common spdlog::spdlog)
rsp_set_warnings(rsp_proto_conversion)

add_executable(rsp_proto_tests config_options_test.cc conversion_test.cc map_file_test.cc
  team_config_test.cc)
target_link_libraries(rsp_proto_tests PRIVATE rsp_proto_conversion GTest::gtest_main)
rsp_set_warnings(rsp_proto_tests)
gtest_discover_tests(rsp_proto_tests DISCOVERY_TIMEOUT 60)
target_sources(rsp_proto_tests PRIVATE config_file_test.cc)
target_compile_definitions(rsp_proto_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# docs/config.md is written by rsp_config_doc from rsp.proto's comments (a descriptor set with
# source info), core's defaults and the options' validation; the test fails when it is stale
# (scripts/make-config-doc.sh rewrites it).
set(RSP_DESCRIPTOR_SET ${CMAKE_CURRENT_BINARY_DIR}/rsp_with_comments.pb)
add_custom_command(OUTPUT ${RSP_DESCRIPTOR_SET}
  COMMAND protobuf::protoc --include_source_info --include_imports
    --descriptor_set_out=${RSP_DESCRIPTOR_SET} -I ${CMAKE_CURRENT_SOURCE_DIR} rsp/v1/rsp.proto
  DEPENDS rsp/v1/rsp.proto
  COMMENT "rsp.proto with its comments, for rsp_config_doc")
add_custom_target(rsp_descriptor_set ALL DEPENDS ${RSP_DESCRIPTOR_SET})
add_executable(rsp_config_doc config_doc_main.cc config_doc.cc)
target_link_libraries(rsp_config_doc PRIVATE rsp_proto_conversion)
add_dependencies(rsp_config_doc rsp_descriptor_set)
rsp_set_warnings(rsp_config_doc)
add_test(NAME config_doc_is_current
  COMMAND sh -c "'$<TARGET_FILE:rsp_config_doc>' '${RSP_DESCRIPTOR_SET}' | diff -u '${PROJECT_SOURCE_DIR}/docs/config.md' - && echo 'docs/config.md is current'")
