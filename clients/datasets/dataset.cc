#include "clients/datasets/dataset.h"

#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <optional>

#include "proto/conversion.h"

namespace rsp::clients {
namespace {

// Splits `line` into numbers; false if any field is not one.
bool ParseNumbers(const std::string& line, std::vector<double>* values) {
  values->clear();
  const char* p = line.c_str();
  for (;;) {
    while (*p == ' ' || *p == '\t' || *p == ',' || *p == '\r') ++p;
    if (*p == '\0') return true;
    char* end = nullptr;
    errno = 0;
    const double value = std::strtod(p, &end);
    if (end == p || errno == ERANGE) return false;
    values->push_back(value);
    p = end;
    if (*p != '\0' && *p != ' ' && *p != '\t' && *p != ',' && *p != '\r') return false;
  }
}

}  // namespace

Trajectory DeadReckon(const std::vector<rsp::v1::SensorMessage>& messages, const core::Pose2& start,
                      const core::MotionModel& model) {
  Trajectory out;
  core::Pose2 pose = start;
  double held_since = 0.0;
  Eigen::Vector2d held = Eigen::Vector2d::Zero();
  std::optional<core::Pose2> first_odometry;
  for (const auto& message : messages) {
    if (message.has_odometry()) {  // Odometric poses: the start, moved as they moved.
      const core::Pose2 odometry = proto::FromProto(message.odometry().pose());
      if (!first_odometry) first_odometry = odometry;
      out.emplace_back(message.time(), start.Compose(first_odometry->Inverse().Compose(odometry)));
      continue;
    }
    if (!message.has_control()) continue;
    if (!out.empty()) {
      pose = model.Apply(pose, model.ToIncrement(held, message.time() - held_since)).pose;
    }
    out.emplace_back(message.time(), pose);
    held_since = message.time();
    held = {message.control().u0(), message.control().u1()};
  }
  return out;
}

core::Status ReadNumericTable(const std::string& path, size_t min_columns,
                              std::vector<std::vector<double>>* rows) {
  std::ifstream file(path);
  if (!file) return core::Status::NotFound("cannot open " + path);
  return ReadNumericTable(file, path, min_columns, rows);
}

core::Status ReadNumericTable(std::istream& file, const std::string& path, size_t min_columns,
                              std::vector<std::vector<double>>* rows) {
  rows->clear();
  std::string line;
  std::vector<double> values;
  for (int number = 1; std::getline(file, line); ++number) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    if (!ParseNumbers(line, &values)) {
      if (rows->empty() && number == 1) continue;  // A header.
      return core::Status::InvalidArgument(path + ":" + std::to_string(number) +
                                           ": not a row of numbers");
    }
    if (values.size() < min_columns) {
      return core::Status::InvalidArgument(path + ":" + std::to_string(number) + ": " +
                                           std::to_string(values.size()) + " columns, expected " +
                                           std::to_string(min_columns));
    }
    rows->push_back(values);
  }
  return core::Status::Ok();
}

}  // namespace rsp::clients
