// rsp_config_doc DESCRIPTOR_SET: prints docs/config.md (proto/config_doc.h).
#include <fstream>
#include <iostream>

#include "proto/config_doc.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: rsp_config_doc DESCRIPTOR_SET  (protoc --include_source_info output)\n";
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  google::protobuf::FileDescriptorSet set;
  if (!in || !set.ParseFromIstream(&in)) {
    std::cerr << "rsp_config_doc: cannot read a descriptor set from " << argv[1] << "\n";
    return 1;
  }
  std::cout << rsp::proto::ConfigReference(set);
  return 0;
}
