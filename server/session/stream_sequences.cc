#include "server/session/stream_sequences.h"

#include <algorithm>
#include <vector>

namespace rsp::server {

StreamSequences::Verdict StreamSequences::Check(const std::string& stream, uint64_t sequence,
                                                uint64_t digest) const {
  Verdict verdict;
  const auto it = streams_.find(stream);
  if (it == streams_.end() || sequence > it->second.last) {
    verdict.last = it == streams_.end() ? 0 : it->second.last;
    if (sequence > verdict.last + 1) {
      verdict.skipped_first = verdict.last + 1;
      verdict.skipped_last = sequence - 1;
    }
    return verdict;
  }
  const Stream& known = it->second;
  verdict.last = known.last;
  const auto found = std::lower_bound(known.recent.begin(), known.recent.end(),
                                      std::make_pair(sequence, uint64_t{0}));
  if (found == known.recent.end() || found->first != sequence) {
    verdict.place = Place::kUnknown;
  } else if (digest == 0 || found->second == 0 || digest == found->second) {
    verdict.place = Place::kResend;  // Equal, or recorded before digests: taken as a re-send.
  } else {
    verdict.place = Place::kReused;
  }
  return verdict;
}

void StreamSequences::Record(const std::string& stream, uint64_t sequence, uint64_t digest) {
  Stream& known = streams_[stream];
  if (sequence <= known.last) return;
  skipped_ += sequence - known.last - 1;
  known.last = sequence;
  known.recent.emplace_back(sequence, digest);
  if (known.recent.size() > kRecentDigests) known.recent.pop_front();
}

uint64_t StreamSequences::Last(const std::string& stream) const {
  const auto it = streams_.find(stream);
  return it == streams_.end() ? 0 : it->second.last;
}

namespace {

// Streams in id order: a snapshot's bytes do not depend on the hash map's order. For a const
// map the entries are const.
template <typename Map>
auto Sorted(Map& streams) {
  std::vector<decltype(&*streams.begin())> sorted;
  for (auto& entry : streams) sorted.push_back(&entry);
  std::sort(sorted.begin(), sorted.end(), [](auto a, auto b) { return a->first < b->first; });
  return sorted;
}

}  // namespace

void StreamSequences::SaveLast(core::StateWriter* out) const {
  out->Put<uint64_t>(streams_.size());
  for (const auto* entry : Sorted(streams_)) {
    out->Put(entry->first);
    out->Put(entry->second.last);
  }
}

bool StreamSequences::LoadLast(core::StateReader* in) {
  uint64_t count = 0;
  if (!in->GetCount(&count, sizeof(uint64_t) * 2)) return false;
  streams_.clear();
  for (uint64_t k = 0; k < count; ++k) {
    std::string stream;
    uint64_t last = 0;
    if (!in->Get(&stream) || !in->Get(&last)) return false;
    streams_[stream].last = last;
  }
  return true;
}

void StreamSequences::SaveRecent(core::StateWriter* out) const {
  out->Put(skipped_);
  for (const auto* entry : Sorted(streams_)) {  // The same streams as SaveLast, in its order.
    out->Put<uint64_t>(entry->second.recent.size());
    for (const auto& [sequence, digest] : entry->second.recent) {
      out->Put(sequence);
      out->Put(digest);
    }
  }
}

bool StreamSequences::LoadRecent(core::StateReader* in) {
  if (!in->Get(&skipped_)) return false;
  for (auto* entry : Sorted(streams_)) {  // The streams LoadLast read, in SaveLast's order.
    Stream& stream = entry->second;
    uint64_t count = 0;
    if (!in->GetCount(&count, sizeof(uint64_t) * 2) || count > kRecentDigests) return false;
    stream.recent.clear();
    uint64_t previous = 0;
    for (uint64_t k = 0; k < count; ++k) {
      uint64_t sequence = 0, digest = 0;
      if (!in->Get(&sequence) || !in->Get(&digest)) return false;
      if (sequence <= previous || sequence > stream.last) return false;  // Increasing, handled.
      stream.recent.emplace_back(sequence, digest);
      previous = sequence;
    }
  }
  return true;
}

}  // namespace rsp::server
