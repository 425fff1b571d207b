#include "proto/config_options.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <string>

#include "proto/config_file.h"

namespace rsp::proto {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

// Every scalar leaf below `descriptor`, as "a.b.c"; Pose2 counts as one leaf and a repeated
// ExtractorConfig as the paths of its oneof's messages ("extractors.cylinders.x").
void CollectLeaves(const Descriptor* descriptor, const std::string& prefix,
                   std::vector<std::string>* out) {
  for (int k = 0; k < descriptor->field_count(); ++k) {
    const FieldDescriptor* field = descriptor->field(k);
    const std::string path = prefix + field->name();
    if (field->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE ||
        field->message_type() == pb::Pose2::descriptor()) {
      out->push_back(path);
    } else if (field->message_type() == pb::ExtractorConfig::descriptor()) {
      for (int j = 0; j < field->message_type()->field_count(); ++j) {
        const FieldDescriptor* kind = field->message_type()->field(j);
        CollectLeaves(kind->message_type(), path + "." + kind->name() + ".", out);
      }
    } else {
      CollectLeaves(field->message_type(), path + ".", out);
    }
  }
}

TEST(ConfigOptionsTest, EveryConfigFieldIsBoundExactlyOnce) {
  std::vector<std::string> leaves;
  CollectLeaves(pb::SessionConfig::descriptor(), "", &leaves);
  std::vector<std::string> bound = BoundConfigPaths();
  std::sort(leaves.begin(), leaves.end());
  std::sort(bound.begin(), bound.end());
  EXPECT_EQ(std::adjacent_find(bound.begin(), bound.end()), bound.end()) << "a path bound twice";
  EXPECT_EQ(leaves, bound);
}

// The message holding `path`'s leaf in `root`, created on the way, and the leaf field.
std::pair<Message*, const FieldDescriptor*> Leaf(Message* root, const std::string& path) {
  Message* message = root;
  size_t begin = 0;
  for (size_t dot; (dot = path.find('.', begin)) != std::string::npos; begin = dot + 1) {
    const FieldDescriptor* field =
        message->GetDescriptor()->FindFieldByName(path.substr(begin, dot - begin));
    message = field->is_repeated()
                  ? message->GetReflection()->MutableRepeatedMessage(message, field, 0)
                  : message->GetReflection()->MutableMessage(message, field);
  }
  return {message, message->GetDescriptor()->FindFieldByName(path.substr(begin))};
}

// Sets the leaf to a value other than the one it holds.
void Perturb(Message* parent, const FieldDescriptor* field) {
  const auto* r = parent->GetReflection();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      r->SetDouble(parent, field, r->GetDouble(*parent, field) * 1.5 + 0.25);
      break;
    case FieldDescriptor::CPPTYPE_INT32:
      r->SetInt32(parent, field, r->GetInt32(*parent, field) + 7);
      break;
    case FieldDescriptor::CPPTYPE_UINT64:
      r->SetUInt64(parent, field, r->GetUInt64(*parent, field) + 7);
      break;
    case FieldDescriptor::CPPTYPE_BOOL:
      r->SetBool(parent, field, !r->GetBool(*parent, field));
      break;
    case FieldDescriptor::CPPTYPE_ENUM: {
      const int now = r->GetEnumValue(*parent, field);
      const auto* values = field->enum_type();
      for (int k = 0; k < values->value_count(); ++k) {
        const int candidate = values->value(k)->number();
        if (candidate != 0 && candidate != now) {
          r->SetEnumValue(parent, field, candidate);
          break;
        }
      }
      break;
    }
    case FieldDescriptor::CPPTYPE_MESSAGE: {  // Pose2.
      auto* pose = static_cast<pb::Pose2*>(r->MutableMessage(parent, field));
      pose->set_x(pose->x() + 0.5);
      pose->set_theta(pose->theta() - 0.25);
      break;
    }
    default:
      FAIL() << "no perturbation for " << field->full_name();
  }
}

// Each field alone changed from the full default config survives proto -> options -> proto,
// and nothing else changes with it: every field reaches its own options member and back.
TEST(ConfigOptionsTest, EachFieldRoundTripsThroughTheOptionsAlone) {
  core::PipelineOptions defaults;
  defaults.extractors = {core::CylinderExtractorOptions{}, core::ReflectorExtractorOptions{}};
  pb::SessionConfig full;
  ToProto(defaults, &full);
  for (const std::string& path : BoundConfigPaths()) {
    SCOPED_TRACE(path);
    pb::SessionConfig changed = full;
    // Reflector options live in the second extractor; Leaf() walks the first.
    const bool reflector = path.rfind("extractors.reflectors.", 0) == 0;
    auto [parent, field] = reflector ? Leaf(changed.mutable_extractors(1),
                                            path.substr(std::string("extractors.").size()))
                                     : Leaf(&changed, path);
    ASSERT_NE(field, nullptr);
    Perturb(parent, field);
    core::PipelineOptions options = defaults;
    ASSERT_TRUE(ApplyConfig(changed, &options).ok());
    pb::SessionConfig back;
    ToProto(options, &back);
    std::string difference;
    google::protobuf::util::MessageDifferencer differencer;
    differencer.ReportDifferencesToString(&difference);
    EXPECT_TRUE(differencer.Compare(changed, back)) << difference;
    EXPECT_FALSE(google::protobuf::util::MessageDifferencer::Equals(full, back));
  }
}

TEST(ConfigOptionsTest, UnsetFieldsKeepTheCoreDefaults) {
  core::PipelineOptions options;
  ASSERT_TRUE(FromProto(pb::SessionConfig(), &options).ok());
  pb::SessionConfig from_defaults, from_empty;
  ToProto(core::PipelineOptions(), &from_defaults);
  ToProto(options, &from_empty);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(from_defaults, from_empty));
  ASSERT_EQ(options.extractors.size(), 1u);
  EXPECT_TRUE(std::holds_alternative<core::CylinderExtractorOptions>(options.extractors[0]));
}

TEST(ConfigOptionsTest, UnknownEnumValuesAndEmptyExtractorsAreRejectedByName) {
  pb::SessionConfig config;
  config.set_algorithm(static_cast<pb::Algorithm>(42));
  core::PipelineOptions options;
  core::Status status = FromProto(config, &options);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("config.algorithm 42 is unknown"), std::string::npos)
      << status.message();
  config.Clear();
  config.add_extractors();
  status = FromProto(config, &options);
  EXPECT_NE(status.message().find("extractors[0] names no extractor"), std::string::npos)
      << status.message();
  config.Clear();
  config.add_extractors()->mutable_reflectors()->set_max_width_m(-1);
  status = FromProto(config, &options);
  EXPECT_NE(status.message().find("extractors[0].reflectors.max_width_m"), std::string::npos)
      << status.message();
}

TEST(ConfigOptionsTest, CylindersAndReflectorsTogetherInConfigOrder) {
  pb::SessionConfig config;
  ASSERT_TRUE(ParseConfigText("extractors { cylinders { min_points: 5 } }\n"
                              "extractors { reflectors { min_intensity: 2 } }",
                              &config)
                  .ok());
  core::PipelineOptions options;
  ASSERT_TRUE(FromProto(config, &options).ok());
  ASSERT_EQ(options.extractors.size(), 2u);
  EXPECT_EQ(std::get<core::CylinderExtractorOptions>(options.extractors[0]).min_points, 5);
  EXPECT_EQ(std::get<core::ReflectorExtractorOptions>(options.extractors[1]).min_intensity, 2.0);
}

// Another language's protobuf JSON printer writes lowerCamelCase names.
TEST(ConfigOptionsTest, CamelCaseJsonConfigIsRead) {
  pb::SessionConfig config;
  ASSERT_TRUE(ParseConfigJson(R"({"laser": {"maxRangeM": 4.5, "robotTSensor": {"x": 0.2}},
                                  "extractors": [{"cylinders": {"maxFitIterations": 9}}],
                                  "particles": {"posePartic)"
                              R"(les": 50}})",
                              &config)
                  .ok());
  core::PipelineOptions options;
  ASSERT_TRUE(FromProto(config, &options).ok());
  EXPECT_EQ(options.laser.max_range_m, 4.5);
  EXPECT_EQ(options.laser.robot_T_sensor.x, 0.2);
  EXPECT_EQ(std::get<core::CylinderExtractorOptions>(options.extractors[0]).max_fit_iterations, 9);
  EXPECT_EQ(options.particles.pose_particles, 50);
}

}  // namespace
}  // namespace rsp::proto

namespace rsp::proto {
namespace {

// Every count a config sets has an upper bound: 2^31 - 1 of any integer option is refused, and
// the refusal names the option (hypotheses_per_scan at 2^31 - 1 once spun a worker forever).
// The seed is a value, not a count: any seed is valid.
TEST(ConfigOptionsTest, EveryCountHasAnUpperBound) {
  core::PipelineOptions defaults;
  defaults.extractors = {core::CylinderExtractorOptions{}, core::ReflectorExtractorOptions{}};
  pb::SessionConfig full;
  ToProto(defaults, &full);
  for (const std::string& path : BoundConfigPaths()) {
    if (path == "seed") continue;
    pb::SessionConfig config = full;
    if (path.rfind("extractors.reflectors.", 0) == 0) {
      config.mutable_extractors()->SwapElements(0, 1);
    }
    const auto [parent, field] = Leaf(&config, path);
    const auto* r = parent->GetReflection();
    switch (field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_INT32:
        r->SetInt32(parent, field, 2147483647);
        break;
      case FieldDescriptor::CPPTYPE_INT64:
        r->SetInt64(parent, field, 2147483647);
        break;
      case FieldDescriptor::CPPTYPE_UINT32:
        r->SetUInt32(parent, field, 2147483647);
        break;
      case FieldDescriptor::CPPTYPE_UINT64:
        r->SetUInt64(parent, field, 2147483647);
        break;
      default:
        continue;
    }
    core::PipelineOptions options;
    const core::Status status = FromProto(config, &options);
    EXPECT_FALSE(status.ok()) << path << " takes 2^31 - 1";
    const std::string leaf = path.substr(path.rfind('.') + 1);
    EXPECT_NE(status.message().find(leaf), std::string::npos) << path << ": " << status.message();
  }
}

// A repeated field is a count too: 60000 empty extractors once made a reply of 5.2 MB.
TEST(ConfigOptionsTest, TheExtractorListIsBounded) {
  pb::SessionConfig config;
  for (int k = 0; k < 17; ++k) config.add_extractors()->mutable_cylinders();
  core::PipelineOptions options;
  const core::Status status = FromProto(config, &options);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("extractors"), std::string::npos) << status.message();
  config.mutable_extractors()->RemoveLast();
  EXPECT_TRUE(FromProto(config, &options).ok());
}

}  // namespace
}  // namespace rsp::proto
