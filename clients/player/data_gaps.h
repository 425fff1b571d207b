#ifndef RSP_CLIENTS_PLAYER_DATA_GAPS_H_
#define RSP_CLIENTS_PLAYER_DATA_GAPS_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <utility>
#include <vector>

namespace rsp::clients {

// Messages of one Player data stream that never arrived, counted from the data itself: Player
// does not say how many it lost. Its 3.1 SYNCH OVERFLOW carries only a flag (drop_count is a
// bool in its message.h), and in PUSH mode it drops silently once a client's queue is full.
// A laser driver numbers its scans: where the ids step by one, a jump counts exactly. Else the
// timestamps do: the stream's period is the mean of its recent intervals, leaving out those past
// 1.5 times their lower quartile (gaps), and an interval over 1.5 periods holds round(interval /
// period)
// - 1 missing messages. The first intervals wait until the period is known. A source that
// paused (a stopped driver) counts the same: its data is missing either way.
class DataGaps {
 public:
  // The next message of the stream: its Player header timestamp and, for a scan, its id.
  void Add(double timestamp, uint32_t id = 0);
  // A new Player connection: what went missing between the two is the reconnect's, not a loss
  // by the server; the period learned is kept.
  void Restart() { has_last_ = false; }

  uint64_t missing() const { return missing_; }
  double largest_gap_s() const { return largest_gap_s_; }

 private:
  static constexpr int kIdStepsTrusted = 3;  // Ids that stepped by one this often count.
  static constexpr size_t kIntervals = 32;   // Recent intervals the period comes from.
  static constexpr size_t kMinIntervals = 8;

  void Judge(double interval, bool counted_by_ids);  // A gap? Then count what it misses.
  double Period() const;

  bool has_last_ = false;
  double last_time_ = 0.0;
  uint32_t last_id_ = 0;
  int id_steps_ = 0;  // Consecutive steps of one seen.
  std::deque<double> recent_;
  std::vector<std::pair<double, bool>> unjudged_;  // (interval, ids counted) before the period.
  uint64_t missing_ = 0;
  double largest_gap_s_ = 0.0;
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_DATA_GAPS_H_
