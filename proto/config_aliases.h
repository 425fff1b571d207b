#ifndef RSP_PROTO_CONFIG_ALIASES_H_
#define RSP_PROTO_CONFIG_ALIASES_H_

#include <string>
#include <vector>

// Config files written for earlier versions of rsp.v1 keep working: their old spellings are
// rewritten to today's before parsing, each rewrite reported as a deprecation note. The
// table of what changed is in config_aliases.cc; data directories (binary SessionConfigs) need
// none of this, since a rename keeps the field's number.
namespace rsp::proto {

// Text format: renamed fields take their new name; the single `extractor { ... }` of the first
// configs becomes `extractors { cylinders { ... } }`. Comments and strings are left alone.
std::string UpgradeConfigText(const std::string& text, std::vector<std::string>* notes);

// The same for protobuf's JSON mapping (keys in either the proto or the camelCase spelling).
// Text that is not a JSON object is returned as it is, for the parser to report.
std::string UpgradeConfigJson(const std::string& json, std::vector<std::string>* notes);

}  // namespace rsp::proto

#endif  // RSP_PROTO_CONFIG_ALIASES_H_
