#include "server/session/trajectory_codec.h"

#include <array>
#include <cstring>
#include <vector>

namespace rsp::server {
namespace {

constexpr int kColumns = 5;  // Time, x, y, heading, robot id.

uint64_t Bits(double value) {
  uint64_t bits = 0;
  std::memcpy(&bits, &value, sizeof(bits));
  return bits;
}

double Value(uint64_t bits) {
  double value = 0.0;
  std::memcpy(&value, &bits, sizeof(value));
  return value;
}

std::array<uint64_t, kColumns> Columns(const TimedPose& pose) {
  return {Bits(pose.robot_time), Bits(pose.pose.x), Bits(pose.pose.y), Bits(pose.pose.theta),
          static_cast<uint64_t>(static_cast<int64_t>(pose.robot_id))};
}

// Wrapping differences: exact whatever the bits, and the inverse is exact too.
uint64_t ZigZag(uint64_t difference) {
  const auto value = static_cast<int64_t>(difference);
  return (difference << 1) ^ static_cast<uint64_t>(value >> 63);
}

uint64_t UnZigZag(uint64_t coded) { return (coded >> 1) ^ (~(coded & 1) + 1); }

}  // namespace

void PutTrajectory(const std::deque<TimedPose>& trajectory, core::StateWriter* out) {
  out->Put<uint64_t>(trajectory.size());
  for (int c = 0; c < kColumns; ++c) {
    uint64_t last = 0, last_step = 0;
    for (const TimedPose& pose : trajectory) {
      const uint64_t value = Columns(pose)[c];
      const uint64_t step = value - last;
      out->PutVarint(ZigZag(step - last_step));
      last = value;
      last_step = step;
    }
  }
}

bool GetTrajectory(core::StateReader* in, std::deque<TimedPose>* trajectory) {
  uint64_t count = 0;
  if (!in->GetCount(&count, kColumns)) return false;  // A varint per column at least.
  std::vector<std::array<uint64_t, kColumns>> rows(count);
  for (int c = 0; c < kColumns; ++c) {
    uint64_t last = 0, last_step = 0;
    for (auto& row : rows) {
      uint64_t coded = 0;
      if (!in->GetVarint(&coded)) return false;
      last_step += UnZigZag(coded);
      last += last_step;
      row[c] = last;
    }
  }
  trajectory->clear();
  for (const auto& row : rows) {
    TimedPose pose;
    pose.robot_time = Value(row[0]);
    pose.pose = {Value(row[1]), Value(row[2]), Value(row[3])};
    pose.robot_id = static_cast<int>(static_cast<int64_t>(row[4]));
    trajectory->push_back(pose);
  }
  return true;
}

}  // namespace rsp::server
