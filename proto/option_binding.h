#ifndef RSP_PROTO_OPTION_BINDING_H_
#define RSP_PROTO_OPTION_BINDING_H_

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "proto/rsp/v1/rsp.pb.h"

// How one option of a config is bound: a proto field path and the options member it reads and
// writes, by reflection. config_options.cc's tables are lists of these.
namespace rsp::proto::internal {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
namespace pb = ::rsp::v1;

// One option: a field path below the table's root message and what it reads and writes. The
// leaf field is handed over with the message that holds it.
template <typename Options>
struct Binding {
  std::string path;
  std::function<core::Status(const Message& parent, const FieldDescriptor* field, Options*)> read;
  std::function<void(const Options&, Message* parent, const FieldDescriptor* field)> write;
};

template <typename T>
T GetScalar(const Message& message, const FieldDescriptor* field) {
  const auto* reflection = message.GetReflection();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return static_cast<T>(reflection->GetDouble(message, field));
    case FieldDescriptor::CPPTYPE_FLOAT:
      return static_cast<T>(reflection->GetFloat(message, field));
    case FieldDescriptor::CPPTYPE_INT32:
      return static_cast<T>(reflection->GetInt32(message, field));
    case FieldDescriptor::CPPTYPE_INT64:
      return static_cast<T>(reflection->GetInt64(message, field));
    case FieldDescriptor::CPPTYPE_UINT32:
      return static_cast<T>(reflection->GetUInt32(message, field));
    case FieldDescriptor::CPPTYPE_UINT64:
      return static_cast<T>(reflection->GetUInt64(message, field));
    case FieldDescriptor::CPPTYPE_BOOL:
      return static_cast<T>(reflection->GetBool(message, field));
    default:
      break;
  }
  return T{};  // The coverage test binds scalars to scalar fields only.
}

template <typename T>
void SetScalar(Message* message, const FieldDescriptor* field, T value) {
  const auto* reflection = message->GetReflection();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return reflection->SetDouble(message, field, static_cast<double>(value));
    case FieldDescriptor::CPPTYPE_FLOAT:
      return reflection->SetFloat(message, field, static_cast<float>(value));
    case FieldDescriptor::CPPTYPE_INT32:
      return reflection->SetInt32(message, field, static_cast<int32_t>(value));
    case FieldDescriptor::CPPTYPE_INT64:
      return reflection->SetInt64(message, field, static_cast<int64_t>(value));
    case FieldDescriptor::CPPTYPE_UINT32:
      return reflection->SetUInt32(message, field, static_cast<uint32_t>(value));
    case FieldDescriptor::CPPTYPE_UINT64:
      return reflection->SetUInt64(message, field, static_cast<uint64_t>(value));
    case FieldDescriptor::CPPTYPE_BOOL:
      return reflection->SetBool(message, field, static_cast<bool>(value));
    default:
      break;
  }
}

template <typename T>
struct IsOptional : std::false_type {};
template <typename T>
struct IsOptional<std::optional<T>> : std::true_type {};

// A number or flag: `access(options)` is the member (a plain value or a std::optional, unset
// when the proto field is).
template <typename Options, typename Access>
Binding<Options> Scalar(std::string path, Access access) {
  using Member = std::remove_reference_t<decltype(access(std::declval<Options&>()))>;
  Binding<Options> binding;
  binding.path = std::move(path);
  binding.read = [access](const Message& parent, const FieldDescriptor* field, Options* o) {
    if constexpr (IsOptional<Member>::value) {
      access(*o) = GetScalar<typename Member::value_type>(parent, field);
    } else {
      access(*o) = GetScalar<Member>(parent, field);
    }
    return core::Status::Ok();
  };
  binding.write = [access](const Options& o, Message* parent, const FieldDescriptor* field) {
    const auto& value = access(o);
    if constexpr (IsOptional<Member>::value) {
      if (value) SetScalar(parent, field, *value);
    } else {
      SetScalar(parent, field, value);
    }
  };
  return binding;
}

// An enum: the proto value of each core value. The proto's 0 (UNSPECIFIED) keeps the default.
template <typename Options, typename Access, typename Core>
Binding<Options> Enum(std::string path, Access access, std::vector<std::pair<int, Core>> values) {
  Binding<Options> binding;
  binding.path = path;
  binding.read = [access, values, path](const Message& parent, const FieldDescriptor* field,
                                        Options* o) {
    const int number = parent.GetReflection()->GetEnumValue(parent, field);
    if (number == 0) return core::Status::Ok();
    for (const auto& [proto_value, core_value] : values) {
      if (proto_value == number) {
        access(*o) = core_value;
        return core::Status::Ok();
      }
    }
    return core::Status::InvalidArgument("config." + path + " " + std::to_string(number) +
                                         " is unknown");
  };
  binding.write = [access, values](const Options& o, Message* parent,
                                   const FieldDescriptor* field) {
    const Core value = access(o);
    for (const auto& [proto_value, core_value] : values) {
      if (core_value == value) parent->GetReflection()->SetEnumValue(parent, field, proto_value);
    }
  };
  return binding;
}

// A Pose2 message field.
template <typename Options, typename Access>
Binding<Options> Pose(std::string path, Access access) {
  Binding<Options> binding;
  binding.path = std::move(path);
  binding.read = [access](const Message& parent, const FieldDescriptor* field, Options* o) {
    const auto& pose =
        static_cast<const pb::Pose2&>(parent.GetReflection()->GetMessage(parent, field));
    access(*o) = core::Pose2{pose.x(), pose.y(), pose.theta()};
    return core::Status::Ok();
  };
  binding.write = [access](const Options& o, Message* parent, const FieldDescriptor* field) {
    const core::Pose2& value = access(o);
    auto* pose = static_cast<pb::Pose2*>(parent->GetReflection()->MutableMessage(parent, field));
    pose->set_x(value.x);
    pose->set_y(value.y);
    pose->set_theta(value.theta);
  };
  return binding;
}

// Splits "a.b.c" into the message path ("a", "b") and the leaf ("c").
inline std::vector<std::string> SplitPath(const std::string& path) {
  std::vector<std::string> parts;
  std::stringstream stream(path);
  for (std::string part; std::getline(stream, part, '.');) parts.push_back(part);
  return parts;
}

// The message holding a binding's leaf field within `root`, or null when an enclosing message
// is not set (nothing below it is).
inline const Message* FindParent(const Message& root, const std::vector<std::string>& parts) {
  const Message* message = &root;
  for (size_t k = 0; k + 1 < parts.size(); ++k) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(parts[k]);
    if (!message->GetReflection()->HasField(*message, field)) return nullptr;
    message = &message->GetReflection()->GetMessage(*message, field);
  }
  return message;
}

inline Message* MutableParent(Message* root, const std::vector<std::string>& parts) {
  Message* message = root;
  for (size_t k = 0; k + 1 < parts.size(); ++k) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(parts[k]);
    message = message->GetReflection()->MutableMessage(message, field);
  }
  return message;
}

template <typename Options>
core::Status Apply(const Message& root, const std::vector<Binding<Options>>& bindings,
                   Options* options) {
  for (const auto& binding : bindings) {
    const auto parts = SplitPath(binding.path);
    const Message* parent = FindParent(root, parts);
    if (!parent) continue;
    const FieldDescriptor* field = parent->GetDescriptor()->FindFieldByName(parts.back());
    // Fields without presence (enums) are always read: their 0 keeps the default.
    if (field->has_presence() && !parent->GetReflection()->HasField(*parent, field)) continue;
    RSP_RETURN_IF_ERROR(binding.read(*parent, field, options));
  }
  return core::Status::Ok();
}

template <typename Options>
void Write(const Options& options, const std::vector<Binding<Options>>& bindings, Message* root) {
  for (const auto& binding : bindings) {
    const auto parts = SplitPath(binding.path);
    Message* parent = MutableParent(root, parts);
    binding.write(options, parent, parent->GetDescriptor()->FindFieldByName(parts.back()));
  }
}

}  // namespace rsp::proto::internal

#endif  // RSP_PROTO_OPTION_BINDING_H_
