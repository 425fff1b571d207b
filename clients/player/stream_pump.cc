#include "clients/player/stream_pump.h"

namespace rsp::clients {

StreamPump::StreamPump(std::unique_ptr<SensorStreamer> streamer, size_t capacity)
    : streamer_(std::move(streamer)),
      capacity_(capacity),
      next_sequence_(streamer_->next_sequence()),
      sender_([this] { Send(); }) {}

StreamPump::~StreamPump() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  if (sender_.joinable()) sender_.join();  // Finish() may have joined it.
}

grpc::Status StreamPump::Push(pb::SensorMessage message, uint64_t* sequence) {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [&] { return queue_.size() < capacity_ || !failed_.ok(); });
  if (!failed_.ok()) return failed_;
  queue_.push_back(std::move(message));
  if (sequence) *sequence = next_sequence_;
  ++next_sequence_;
  changed_.notify_all();
  return grpc::Status::OK;
}

grpc::Status StreamPump::Finish() {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return (queue_.empty() && !sending_) || !failed_.ok(); });
    if (!failed_.ok()) return failed_;
    stopping_ = true;  // Nothing more comes: the sender ends.
  }
  changed_.notify_all();
  sender_.join();
  return streamer_->Finish();
}

size_t StreamPump::backlog() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size() + (sending_ ? 1 : 0) + streamer_->unacknowledged();
}

void StreamPump::Send() {
  for (;;) {
    pb::SensorMessage message;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // A batch being gathered goes within its latency bound when Player goes quiet.
      const auto ready = [&] { return !queue_.empty() || stopping_; };
      if (!ready() && streamer_->batch_ms().count() > 0 &&
          !changed_.wait_for(lock, streamer_->batch_ms(), ready)) {
        sending_ = true;
        lock.unlock();
        const grpc::Status flushed = streamer_->Flush();
        lock.lock();
        sending_ = false;
        if (!flushed.ok()) failed_ = flushed;
        changed_.notify_all();
        if (!flushed.ok()) return;
        continue;
      }
      changed_.wait(lock, ready);
      if (queue_.empty()) return;  // Stopping, and all is sent.
      message = std::move(queue_.front());
      queue_.pop_front();
      sending_ = true;
    }
    changed_.notify_all();  // Room in the queue.
    const grpc::Status status = streamer_->Send(std::move(message));
    bytes_sent_ = streamer_->bytes_sent();  // The sender's own: read here, published.
    {
      std::lock_guard<std::mutex> lock(mutex_);
      sending_ = false;
      if (!status.ok()) failed_ = status;
    }
    changed_.notify_all();
    if (!status.ok()) return;
  }
}

}  // namespace rsp::clients
