#ifndef RSP_CORE_COMMON_STATE_IO_H_
#define RSP_CORE_COMMON_STATE_IO_H_

#include <Eigen/Core>
#include <cstdint>
#include <cstring>
#include <optional>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "core/common/pose2.h"
#include "core/common/status.h"

// A session's whole estimate as bytes (a snapshot), bit for bit: numbers as their in-memory
// little-endian bytes (x86-64 and arm64 alike), sizes before contents. Each stage writes and
// reads its own part in the same order; the reader checks every length, so damaged bytes give
// an error, never an out-of-bounds read.
namespace rsp::core {

// The layout snapshots are written in, and the oldest one still read. 2: calibration and the
// consistency monitor; 3: the pipeline's unconfirmed time jump, its counts of time gaps and of
// fused detections; 4: a session's count of skipped sequence numbers and the digests of its
// streams' recent messages (what a re-send is compared with), map maintenance's merges.
// 5: refused merges of suspected doubles (their evidence at the refusal, and their count), the
// landmark pairs closer than maintenance.min_separation_m, the consistency monitor's summed
// corrections. 6: the MPF's odometer of landmark sightings (particles.independent_sighting_m)
// and its time budget's cost per particle. 7: the robots that joined a team session. 8: the
// smoother's keyframe chains (a robot per chain, robot sightings, each robot's calibration).
// 9: a session's trajectory by columns, as varints of second differences (trajectory_codec.h).
inline constexpr uint32_t kStateLayout = 9;
inline constexpr uint32_t kOldestStateLayout = 2;

class StateWriter {
 public:
  template <typename T, typename = std::enable_if_t<std::is_arithmetic_v<T>>>
  void Put(T value) {
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void Put(const std::string& text) {
    Put<uint64_t>(text.size());
    bytes_.append(text);
  }
  template <typename T>
  void PutOptional(const std::optional<T>& value) {
    Put<uint8_t>(value.has_value());
    if (value) Put(*value);
  }
  // Any Eigen matrix or vector, fixed or dynamic: its size, then its coefficients.
  template <typename Derived>
  void PutMatrix(const Eigen::MatrixBase<Derived>& matrix) {
    Put<int64_t>(matrix.rows());
    Put<int64_t>(matrix.cols());
    for (Eigen::Index c = 0; c < matrix.cols(); ++c) {
      for (Eigen::Index r = 0; r < matrix.rows(); ++r) Put<double>(matrix(r, c));
    }
  }

  void Put(const Pose2& pose) {
    Put(pose.x);
    Put(pose.y);
    Put(pose.theta);
  }
  template <typename T>
  void PutVector(const std::vector<T>& values) {
    Put<uint64_t>(values.size());
    for (const T& value : values) Put(value);
  }

  // A standard random engine's whole state (its text form, exact by the standard).
  template <typename Engine>
  void PutEngine(const Engine& engine) {
    std::ostringstream text;
    text << engine;
    Put(text.str());
  }

  // LEB128: 7 bits a byte, small values in one.
  void PutVarint(uint64_t value) {
    for (; value >= 0x80; value >>= 7) bytes_.push_back(static_cast<char>((value & 0x7f) | 0x80));
    bytes_.push_back(static_cast<char>(value));
  }

  const std::string& bytes() const { return bytes_; }
  std::string Take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class StateReader {
 public:
  explicit StateReader(const std::string& bytes) : bytes_(bytes) {}

  // The layout version the bytes were written in (this build's unless the caller, having read
  // it from the bytes, sets it), so that a part added later is read only from states that
  // have it.
  uint32_t layout() const { return layout_; }
  void set_layout(uint32_t layout) { layout_ = layout; }

  template <typename T, typename = std::enable_if_t<std::is_arithmetic_v<T>>>
  bool Get(T* value) {
    if (!Has(sizeof(T))) return false;
    std::memcpy(value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return true;
  }
  bool Get(std::string* text) {
    uint64_t size = 0;
    if (!Get(&size) || !Has(size)) return Fail();
    text->assign(bytes_, at_, size);
    at_ += size;
    return true;
  }
  template <typename T>
  bool GetOptional(std::optional<T>* value) {
    uint8_t present = 0;
    if (!Get(&present) || present > 1) return Fail();
    if (!present) {
      value->reset();
      return true;
    }
    T got{};
    if (!Get(&got)) return false;
    *value = got;
    return true;
  }
  // Reads a matrix written by PutMatrix; a fixed-size one must have its own size.
  template <typename Derived>
  bool GetMatrix(Eigen::PlainObjectBase<Derived>* matrix) {
    int64_t rows = 0, cols = 0;
    if (!Get(&rows) || !Get(&cols) || rows < 0 || cols < 0) return Fail();
    if ((Derived::RowsAtCompileTime != Eigen::Dynamic && rows != Derived::RowsAtCompileTime) ||
        (Derived::ColsAtCompileTime != Eigen::Dynamic && cols != Derived::ColsAtCompileTime)) {
      return Fail();
    }
    // Each size bounded, and their product by what is left (no overflow on the way).
    const uint64_t left = (bytes_.size() - at_) / sizeof(double);
    if (rows > (int64_t{1} << 31) || cols > (int64_t{1} << 31) ||
        (rows > 0 && static_cast<uint64_t>(cols) > left / static_cast<uint64_t>(rows))) {
      return Fail();
    }
    matrix->resize(rows, cols);
    for (Eigen::Index c = 0; c < cols; ++c) {
      for (Eigen::Index r = 0; r < rows; ++r) Get(&(*matrix)(r, c));
    }
    return true;
  }
  // A count of items that each take at least `item_bytes`: bounded by what is left.
  bool GetCount(uint64_t* count, size_t item_bytes) {
    if (!Get(count) || (item_bytes > 0 && *count > (bytes_.size() - at_) / item_bytes)) {
      return Fail();
    }
    return true;
  }

  bool GetVarint(uint64_t* value) {
    *value = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      uint8_t byte = 0;
      if (!Get(&byte)) return false;
      *value |= static_cast<uint64_t>(byte & 0x7f) << shift;
      if ((byte & 0x80) == 0) return true;
    }
    return Fail();  // Longer than 10 bytes: not one this writer made.
  }

  bool Get(Pose2* pose) { return Get(&pose->x) && Get(&pose->y) && Get(&pose->theta); }
  template <typename T>
  bool GetVector(std::vector<T>* values) {
    uint64_t count = 0;
    if (!GetCount(&count, 1)) return false;
    values->resize(count);
    for (T& value : *values) {
      if (!Get(&value)) return false;
    }
    return true;
  }

  template <typename Engine>
  bool GetEngine(Engine* engine) {
    std::string text;
    if (!Get(&text)) return false;
    std::istringstream in(text);
    in >> *engine;
    return in ? true : Fail();
  }

  bool ok() const { return ok_; }
  bool done() const { return ok_ && at_ == bytes_.size(); }
  // What a failed read becomes.
  Status Error(const std::string& what) const {
    return {StatusCode::kDataLoss, "the snapshot's " + what + " does not read back (byte " +
                                       std::to_string(at_) + " of " +
                                       std::to_string(bytes_.size()) + ")"};
  }

 private:
  bool Has(uint64_t size) {
    if (ok_ && size <= bytes_.size() - at_) return true;
    return Fail();
  }
  bool Fail() {
    ok_ = false;
    return false;
  }

  const std::string& bytes_;
  size_t at_ = 0;
  bool ok_ = true;
  uint32_t layout_ = kStateLayout;  // This build's, unless the bytes say otherwise.
};

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_STATE_IO_H_
