#ifndef RSP_PROTO_CONFIG_DOC_H_
#define RSP_PROTO_CONFIG_DOC_H_

#include <google/protobuf/descriptor.pb.h>

#include <string>

// docs/config.md, written from what the code says rather than by hand: every option the
// binding tables know (config_options.cc), its type, its comment in rsp.proto, its default
// (core's, through ToProto) and its bounds (what Validate() answers to out-of-range values).
namespace rsp::proto {

// `with_comments` is rsp.proto compiled by protoc with --include_source_info (and its imports).
// INVALID_ARGUMENT-free: an option missing from it is listed without a comment.
std::string ConfigReference(const google::protobuf::FileDescriptorSet& with_comments);

}  // namespace rsp::proto

#endif  // RSP_PROTO_CONFIG_DOC_H_
