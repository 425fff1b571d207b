#ifndef RSP_SERVER_SESSION_TIME_COLLATOR_H_
#define RSP_SERVER_SESSION_TIME_COLLATOR_H_

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <deque>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace rsp::server {

// Puts the inputs of a team's streams into one robot-time order: the robots stream apart, and
// a sighting of one robot by another needs both estimates at its time. Each stream stays in
// its own order (its acknowledgements do); across streams, the input with the earliest time is
// released once every other robot of the team has sent something at least as late, so nothing
// older can still come from it. A robot is not waited for once its input has ended (Finish) or
// it has sent nothing for `stale_after` of wall time the worker spent waiting (a dropped link,
// a robot not switched on: the count starts when the collator is made; see Credit). Holding
// `capacity` items it is full: the worker then brings only what it waits for (Awaited); past
// twice that the earliest goes regardless. Live robots stream in real time, so an input waits
// about one message period of the slowest robot; a replay faster than real time goes at the
// pace of its slowest stream. Not thread-safe (the session's worker owns it).
template <typename Item>
class TimeCollator {
 public:
  using Clock = std::chrono::steady_clock;

  TimeCollator(int robots, Clock::duration stale_after, size_t capacity, Clock::time_point now)
      : stale_after_(stale_after), capacity_(capacity), robots_(std::max(robots, 0)) {
    for (Robot& robot : robots_) robot.last_arrival = now;
  }

  // `robot`: the item's robot (one outside the team waits for the others but is waited for by
  // none); `time`: its robot time (NaN, an item without one, takes its stream's last).
  void Push(const std::string& stream, int robot, double time, Item item, Clock::time_point now) {
    Stream& s = streams_[stream];
    if (!(time == time)) time = s.last_time;
    s.last_time = std::max(s.last_time, time);
    if (robot >= 0 && robot < static_cast<int>(robots_.size())) {
      Robot& r = robots_[robot];
      r.last_time = std::max(r.last_time, time);
      r.last_arrival = now;
      r.finished = false;
      ++r.held;
    }
    s.held.push_back({time, robot, arrivals_++, std::move(item)});
    ++held_;
  }

  // A robot joining the team: waited for from now on, like the others (its items already held,
  // pushed while it was outside the team, are its own).
  void AddRobot(Clock::time_point now) {
    Robot robot;
    robot.last_arrival = now;
    const int id = static_cast<int>(robots_.size());
    for (const auto& [name, stream] : streams_) {
      for (const Held& held : stream.held) {
        if (held.robot != id) continue;
        ++robot.held;
        robot.last_time = std::max(robot.last_time, held.time);
      }
    }
    robots_.push_back(robot);
  }
  int robots() const { return static_cast<int>(robots_.size()); }

  // The worker was busy applying inputs for `busy`: no stream could be heard meanwhile (each
  // waits for the worker's queue), so that time is not a robot's silence.
  void Credit(Clock::duration busy) {
    for (Robot& robot : robots_) robot.last_arrival += busy;
  }

  // The robot's input has ended: it is not waited for until it sends again.
  void Finish(int robot) {
    if (robot >= 0 && robot < static_cast<int>(robots_.size())) robots_[robot].finished = true;
  }

  // The next item in robot-time order, or nothing while an earlier one may still come (or
  // nothing is held). `drain`: release in order without waiting (closing).
  std::optional<Item> Pop(Clock::time_point now, bool drain = false) {
    const auto earliest = Earliest();
    if (earliest == streams_.end()) return std::nullopt;
    if (!drain && held_ <= 2 * capacity_ && !Awaited(earliest->second.held.front(), now).empty()) {
      return std::nullopt;  // A robot may still send something earlier.
    }
    Item item = std::move(earliest->second.held.front().item);
    const uint64_t arrival = earliest->second.held.front().arrival;
    const int robot = earliest->second.held.front().robot;
    if (robot >= 0 && robot < static_cast<int>(robots_.size())) --robots_[robot].held;
    earliest->second.held.pop_front();
    --held_;
    reordered_ += arrival < released_arrival_;
    released_arrival_ = std::max(released_arrival_, arrival);
    return item;
  }

  size_t held() const { return held_; }
  // Held to capacity: the worker should bring only what the earliest item waits for (the
  // robots ahead wait in the session's queue, where each has its share); past twice the
  // capacity the earliest goes regardless.
  bool full() const { return held_ >= capacity_; }
  // The robots the earliest held item waits for: each has sent nothing as late, holds nothing,
  // and is neither finished nor stale.
  std::vector<int> Awaited(Clock::time_point now) const {
    const auto earliest = Earliest();
    if (earliest == streams_.end()) return {};
    return Awaited(earliest->second.held.front(), now);
  }
  // Items released before one that arrived earlier: the order the collation changed.
  uint64_t reordered() const { return reordered_; }

 private:
  struct Held {
    double time;
    int robot;
    uint64_t arrival;
    Item item;
  };
  struct Stream {
    std::deque<Held> held;
    double last_time = -std::numeric_limits<double>::infinity();
  };
  struct Robot {
    double last_time = -std::numeric_limits<double>::infinity();
    Clock::time_point last_arrival;
    bool finished = false;
    int held = 0;  // Its items held now.
  };

  // The stream whose next item is the earliest (end() when nothing is held).
  typename std::map<std::string, Stream>::const_iterator Earliest() const {
    auto earliest = streams_.end();
    for (auto it = streams_.begin(); it != streams_.end(); ++it) {
      if (it->second.held.empty()) continue;
      if (earliest == streams_.end() ||
          it->second.held.front().time < earliest->second.held.front().time) {
        earliest = it;
      }
    }
    return earliest;
  }
  typename std::map<std::string, Stream>::iterator Earliest() {
    for (auto it = streams_.begin(); it != streams_.end();) {
      // An empty stream's order is kept by its items: nothing else to keep.
      it = it->second.held.empty() ? streams_.erase(it) : std::next(it);
    }
    const auto found = std::as_const(*this).Earliest();
    return found == streams_.cend() ? streams_.end() : streams_.find(found->first);
  }
  std::vector<int> Awaited(const Held& front, Clock::time_point now) const {
    std::vector<int> awaited;
    for (size_t r = 0; r < robots_.size(); ++r) {
      const Robot& robot = robots_[r];
      // A robot with items held already sent something later than all of them, or queued
      // them behind this one in its stream (one stream may carry several robots).
      if (static_cast<int>(r) == front.robot || robot.finished || robot.held > 0) continue;
      if (robot.last_time < front.time && now - robot.last_arrival < stale_after_) {
        awaited.push_back(static_cast<int>(r));
      }
    }
    return awaited;
  }

  const Clock::duration stale_after_;
  const size_t capacity_;
  std::map<std::string, Stream> streams_;
  std::vector<Robot> robots_;
  size_t held_ = 0;
  uint64_t arrivals_ = 0;
  uint64_t released_arrival_ = 0;
  uint64_t reordered_ = 0;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_TIME_COLLATOR_H_
