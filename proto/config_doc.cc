#include "proto/config_doc.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/text_format.h>

#include <regex>
#include <set>
#include <sstream>
#include <vector>

#include "proto/config_options.h"

namespace rsp::proto {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::DescriptorPool;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

std::vector<std::string> Split(const std::string& path) {
  std::vector<std::string> parts;
  std::stringstream stream(path);
  for (std::string part; std::getline(stream, part, '.');) parts.push_back(part);
  return parts;
}

// The message holding the leaf of `path` below `root`, made on the way ("extractors" is the
// first element of the repeated field, with its oneof member made).
Message* MutableParent(Message* root, const std::vector<std::string>& parts) {
  Message* message = root;
  for (size_t k = 0; k + 1 < parts.size(); ++k) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(parts[k]);
    const Reflection* reflection = message->GetReflection();
    if (field->is_repeated()) {
      message = reflection->FieldSize(*message, field) > 0
                    ? reflection->MutableRepeatedMessage(message, field, 0)
                    : reflection->AddMessage(message, field);
    } else {
      message = reflection->MutableMessage(message, field);
    }
  }
  return message;
}

const Message* FindParent(const Message& root, const std::vector<std::string>& parts) {
  const Message* message = &root;
  for (size_t k = 0; k + 1 < parts.size(); ++k) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(parts[k]);
    const Reflection* reflection = message->GetReflection();
    if (field->is_repeated()) {
      if (reflection->FieldSize(*message, field) == 0) return nullptr;
      message = &reflection->GetRepeatedMessage(*message, field, 0);
    } else {
      message = &reflection->GetMessage(*message, field);
    }
  }
  return message;
}

// The leaf's value as the config would spell it.
std::string ValueText(const Message& parent, const FieldDescriptor* field) {
  if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
    const std::string fields = parent.GetReflection()->GetMessage(parent, field).ShortDebugString();
    return fields.empty() ? "all zero" : "{ " + fields + " }";
  }
  std::string text;
  google::protobuf::TextFormat::PrintFieldValueToString(parent, field, -1, &text);
  return text;
}

bool IsNumber(const FieldDescriptor* field) {
  return field->cpp_type() != FieldDescriptor::CPPTYPE_BOOL &&
         field->cpp_type() != FieldDescriptor::CPPTYPE_ENUM &&
         field->cpp_type() != FieldDescriptor::CPPTYPE_STRING &&
         field->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE;
}

// Values far below, far above and outside every bound, in the field's own type.
std::vector<std::string> Probes(const FieldDescriptor* field) {
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
    case FieldDescriptor::CPPTYPE_FLOAT:
      return {"-1e18", "-1", "0", "1e18", "nan"};
    case FieldDescriptor::CPPTYPE_UINT32:
    case FieldDescriptor::CPPTYPE_UINT64:
      return {"0", "2000000000"};
    default:
      return {"-2000000000", "-1", "0", "2000000000"};
  }
}

// What Validate() says to the option set far below, far above and to NaN: its bounds in its own
// words, without the value it got. Empty when it takes every value tried.
std::string Bounds(const pb::SessionConfig& defaults, const std::string& path) {
  const std::vector<std::string> parts = Split(path);
  std::set<std::string> said;
  std::vector<std::string> ordered;
  pb::SessionConfig scratch = defaults;
  const FieldDescriptor* field =
      MutableParent(&scratch, parts)->GetDescriptor()->FindFieldByName(parts.back());
  for (const std::string& value : Probes(field)) {
    pb::SessionConfig probe = defaults;
    google::protobuf::TextFormat::ParseFieldValueFromString(value, field,
                                                            MutableParent(&probe, parts));
    core::PipelineOptions options;
    const core::Status status = FromProto(probe, &options);
    if (status.ok()) continue;
    std::string message = status.message();
    if (const size_t got = message.find(", got "); got != std::string::npos) message.resize(got);
    // The probe's own value, where a message quotes it: "a (1e18) must be < b (4)".
    static const std::regex kQuoted(R"( \([-+0-9.einfa]+\))");
    message = std::regex_replace(message, kQuoted, "");
    if (said.insert(message).second) ordered.push_back(message);
  }
  std::string text;
  for (const auto& message : ordered) text += (text.empty() ? "" : "; ") + message;
  return text;
}

// A field's comment in rsp.proto (leading, else trailing), on one line.
std::string Comment(const DescriptorPool& pool, const FieldDescriptor* field) {
  const FieldDescriptor* documented = pool.FindFieldByName(field->full_name());
  if (!documented) return {};
  google::protobuf::SourceLocation location;
  if (!documented->GetSourceLocation(&location)) return {};
  std::string text =
      !location.leading_comments.empty() ? location.leading_comments : location.trailing_comments;
  std::string flat;
  bool space = false;
  for (const char c : text) {
    if (c == '\n' || c == ' ' || c == '\t') {
      space = !flat.empty();
      continue;
    }
    if (space) flat += ' ';
    space = false;
    flat += c;
  }
  return flat;
}

// Words wrapped to `width` columns, continuation lines indented by `indent`.
std::string Wrap(const std::string& text, size_t width, size_t indent) {
  std::istringstream words(text);
  std::string out, line;
  for (std::string word; words >> word;) {
    if (!line.empty() && line.size() + 1 + word.size() > width) {
      out += line + "\n";
      line = std::string(indent, ' ');
    } else if (!line.empty() && line.find_first_not_of(' ') != std::string::npos) {
      line += ' ';
    }
    line += word;
  }
  return out + line + "\n";
}

std::string TypeName(const FieldDescriptor* field) {
  if (field->cpp_type() == FieldDescriptor::CPPTYPE_ENUM) return field->enum_type()->name();
  if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) return field->message_type()->name();
  return field->type_name();
}

}  // namespace

std::string ConfigReference(const google::protobuf::FileDescriptorSet& with_comments) {
  DescriptorPool pool;
  for (const auto& file : with_comments.file()) pool.BuildFile(file);

  core::PipelineOptions defaults;
  defaults.extractors = {core::CylinderExtractorOptions{}, core::ReflectorExtractorOptions{}};
  pb::SessionConfig written;
  ToProto(defaults, &written);
  // One extractor of each kind, each in its own element: "extractors.reflectors.*" probes go
  // into an element of their own kind.
  pb::SessionConfig cylinder_defaults = written, reflector_defaults = written;
  cylinder_defaults.mutable_extractors()->DeleteSubrange(1, 1);
  reflector_defaults.mutable_extractors()->DeleteSubrange(0, 1);

  std::string out =
      "# Session options\n\n"
      "Every option of `SessionConfig` (`proto/rsp/v1/rsp.proto`), the message a config file\n"
      "holds (`configs/*.textproto`, or JSON). Generated by `scripts/make-config-doc.sh` from\n"
      "the proto's comments, core's defaults and what each option's `Validate()` refuses; a test\n"
      "fails when this page is stale. An option left out keeps its default. `extractors` is a\n"
      "repeated field: each element is `cylinders { ... }` or `reflectors { ... }`.\n";
  std::string section;
  for (const std::string& path : BoundConfigPaths()) {
    const std::vector<std::string> parts = Split(path);
    const bool reflector = path.rfind("extractors.reflectors.", 0) == 0;
    const pb::SessionConfig& base = reflector ? reflector_defaults : cylinder_defaults;
    const std::string group = parts.size() == 1 ? "session" : path.substr(0, path.rfind('.'));
    if (group != section) {
      section = group;
      out += "\n## " + (group == "session" ? std::string("Top level") : "`" + group + "`") + "\n\n";
    }
    pb::SessionConfig scratch = base;
    const Message* parent = FindParent(scratch, parts);
    const FieldDescriptor* field =
        MutableParent(&scratch, parts)->GetDescriptor()->FindFieldByName(parts.back());
    std::string line =
        "- `" + path + "` (" + TypeName(field) + ", default " + ValueText(*parent, field) + ")";
    std::string comment = Comment(pool, field);
    if (!comment.empty() && comment.back() != '.') comment += '.';
    line += comment.empty() ? "." : ": " + comment;
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_ENUM) {
      std::string values;
      for (int k = 1; k < field->enum_type()->value_count(); ++k) {  // 0: the default.
        values += std::string(values.empty() ? "" : ", ") + field->enum_type()->value(k)->name();
      }
      line += " One of " + values + ".";
    }
    if (IsNumber(field)) {
      if (const std::string bounds = Bounds(base, path); !bounds.empty()) {
        line += " Refused: " + bounds + ".";
      }
    }
    out += Wrap(line, 100, 2);
  }
  return out;
}

}  // namespace rsp::proto
