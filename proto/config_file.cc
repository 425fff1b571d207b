#include "proto/config_file.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <spdlog/spdlog.h>

#include "common/text_file.h"
#include "proto/config_aliases.h"
#include "proto/config_options.h"

namespace rsp::proto {
namespace {

// Keeps the first parse error with its position.
class FirstError : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, int column, const std::string& message) override {
    if (error_.empty()) {
      error_ = "line " + std::to_string(line + 1) + ", column " + std::to_string(column + 1) +
               ": " + message;
    }
  }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

// Each deprecated spelling a config used, once per parse (config_aliases.h).
void WarnDeprecated(const std::vector<std::string>& notes) {
  for (const std::string& note : notes) spdlog::warn("{}", note);
}

}  // namespace

core::Status ParseConfigText(const std::string& text, rsp::v1::SessionConfig* config) {
  google::protobuf::TextFormat::Parser parser;
  FirstError errors;
  parser.RecordErrorsTo(&errors);
  std::vector<std::string> notes;
  const std::string upgraded = UpgradeConfigText(text, &notes);
  WarnDeprecated(notes);
  if (!parser.ParseFromString(upgraded, config)) {
    return core::Status::InvalidArgument("config (text format): " + errors.error());
  }
  return core::Status::Ok();
}

core::Status ParseConfigJson(const std::string& json, rsp::v1::SessionConfig* config) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  std::vector<std::string> notes;
  const std::string upgraded = UpgradeConfigJson(json, &notes);
  WarnDeprecated(notes);
  const auto status = google::protobuf::util::JsonStringToMessage(upgraded, config, options);
  if (!status.ok()) {
    return core::Status::InvalidArgument("config (JSON): " + std::string(status.message()));
  }
  return core::Status::Ok();
}

core::Status LoadConfigFile(const std::string& path, rsp::v1::SessionConfig* config) {
  std::string text;
  RSP_RETURN_IF_ERROR(common::ReadTextFile(path, "config file", &text));
  const bool json = path.size() >= 5 && path.compare(path.size() - 5, 5, ".json") == 0;
  const core::Status status = json ? ParseConfigJson(text, config) : ParseConfigText(text, config);
  if (!status.ok()) return core::Status::InvalidArgument(path + ": " + status.message());
  return core::Status::Ok();
}

core::Status LoadTeamConfigFile(const std::string& path, rsp::v1::TeamConfig* team) {
  std::string text;
  RSP_RETURN_IF_ERROR(common::ReadTextFile(path, "team config file", &text));
  if (path.size() >= 5 && path.compare(path.size() - 5, 5, ".json") == 0) {
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = false;
    const auto status = google::protobuf::util::JsonStringToMessage(text, team, options);
    if (status.ok()) return core::Status::Ok();
    return core::Status::InvalidArgument(
        path + " (a TeamConfig in JSON): " + std::string(status.message()));
  }
  google::protobuf::TextFormat::Parser parser;
  FirstError errors;
  parser.RecordErrorsTo(&errors);
  if (parser.ParseFromString(text, team)) return core::Status::Ok();
  return core::Status::InvalidArgument(path +
                                       " (a TeamConfig in protobuf text): " + errors.error());
}

core::Status LoadPipelineOptions(const std::string& path, core::PipelineOptions* options) {
  rsp::v1::SessionConfig config;
  RSP_RETURN_IF_ERROR(LoadConfigFile(path, &config));
  return FromProto(config, options);
}

}  // namespace rsp::proto
