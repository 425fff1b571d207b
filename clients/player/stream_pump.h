#ifndef RSP_CLIENTS_PLAYER_STREAM_PUMP_H_
#define RSP_CLIENTS_PLAYER_STREAM_PUMP_H_

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

#include "clients/lib/rsp_client.h"

// Sends a SensorStreamer's messages on a thread of its own, behind a bounded queue, so that the
// bridge's reading of Player never waits for rsp-server: a reconnect (an outage of the server,
// a cut link) runs on the sender's thread while Player is still read and queued here. Push and
// Finish belong to one thread (the reader).
namespace rsp::clients {

class StreamPump {
 public:
  StreamPump(std::unique_ptr<SensorStreamer> streamer, size_t capacity);
  ~StreamPump();  // Stops the sender (what is still queued is not sent: Finish() first).

  StreamPump(const StreamPump&) = delete;
  StreamPump& operator=(const StreamPump&) = delete;

  // Queues one message (its sequence, the value returned, is the streamer's: in push order).
  // Blocks only while `capacity` messages are queued. Fails once the sender has failed.
  grpc::Status Push(pb::SensorMessage message, uint64_t* sequence = nullptr);
  // Waits until everything queued is sent, then for its acknowledgement (SensorStreamer).
  grpc::Status Finish();

  // Messages queued here plus those sent and not yet acknowledged: the link's backlog.
  size_t backlog() const;
  uint64_t bytes_sent() const { return bytes_sent_; }
  // The streamer, once Finish() has returned.
  const SensorStreamer& streamer() const { return *streamer_; }

 private:
  void Send();  // The sender thread.

  std::unique_ptr<SensorStreamer> streamer_;
  const size_t capacity_;
  uint64_t next_sequence_;  // The reader's: the sequence the next pushed message gets.
  std::atomic<uint64_t> bytes_sent_{0};

  mutable std::mutex mutex_;  // Guards queue_, sending_, stopping_ and failed_.
  std::condition_variable changed_;
  std::deque<pb::SensorMessage> queue_;
  bool sending_ = false;  // The sender holds a message it took from queue_.
  bool stopping_ = false;
  grpc::Status failed_;
  std::thread sender_;  // Last: starts after the members it uses.
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_STREAM_PUMP_H_
