#include "server/session/stream_sequences.h"

#include <gtest/gtest.h>

namespace rsp::server {
namespace {

using Place = StreamSequences::Place;

TEST(StreamSequencesTest, TellsTheNextAJumpAResendAndAReuseApart) {
  StreamSequences sequences;
  for (uint64_t k = 1; k <= 5; ++k) sequences.Record("a", k, 100 + k);
  EXPECT_EQ(sequences.Check("a", 6, 1).place, Place::kNext);
  EXPECT_FALSE(sequences.Check("a", 6, 1).skipped());
  const auto jump = sequences.Check("a", 9, 1);
  EXPECT_EQ(jump.place, Place::kNext);
  EXPECT_EQ(jump.skipped_first, 6u);
  EXPECT_EQ(jump.skipped_last, 8u);
  EXPECT_EQ(sequences.Check("a", 3, 103).place, Place::kResend);
  EXPECT_EQ(sequences.Check("a", 3, 0).place, Place::kResend);  // Digest not known.
  EXPECT_EQ(sequences.Check("a", 3, 104).place, Place::kReused);
  sequences.Record("a", 9, 109);
  EXPECT_EQ(sequences.skipped(), 3u);
  EXPECT_EQ(sequences.Check("a", 7, 107).place, Place::kUnknown);  // Jumped over.
  EXPECT_EQ(sequences.Check("b", 1, 1).place, Place::kNext);       // Streams are apart.
  EXPECT_EQ(sequences.Last("a"), 9u);
  EXPECT_EQ(sequences.Last("b"), 0u);
}

TEST(StreamSequencesTest, KeepsTheMostRecentDigestsOnly) {
  StreamSequences sequences;
  const uint64_t count = StreamSequences::kRecentDigests + 10;
  for (uint64_t k = 1; k <= count; ++k) sequences.Record("a", k, k);
  EXPECT_EQ(sequences.Check("a", 10, 10).place, Place::kUnknown);
  EXPECT_EQ(sequences.Check("a", 11, 11).place, Place::kResend);
  EXPECT_EQ(sequences.Check("a", count, count + 1).place, Place::kReused);
}

TEST(StreamSequencesTest, ASnapshotKeepsLastSkippedAndDigests) {
  StreamSequences sequences;
  sequences.Record("b", 2, 22);
  sequences.Record("a", 1, 11);
  sequences.Record("a", 4, 44);
  core::StateWriter out;
  sequences.SaveLast(&out);
  out.Put<int>(5);  // What the session writes between the two parts.
  sequences.SaveRecent(&out);
  const std::string bytes = out.Take();

  core::StateReader in(bytes);
  StreamSequences loaded;
  int between = 0;
  ASSERT_TRUE(loaded.LoadLast(&in));
  ASSERT_TRUE(in.Get(&between));
  ASSERT_TRUE(loaded.LoadRecent(&in));
  EXPECT_TRUE(in.done());
  EXPECT_EQ(between, 5);
  EXPECT_EQ(loaded.Last("a"), 4u);
  EXPECT_EQ(loaded.Last("b"), 2u);
  EXPECT_EQ(loaded.skipped(), sequences.skipped());
  EXPECT_EQ(loaded.Check("a", 4, 45).place, Place::kReused);
  EXPECT_EQ(loaded.Check("b", 2, 22).place, Place::kResend);

  // Cut short, or digests that are not increasing: refused.
  const std::string cut_bytes = bytes.substr(0, bytes.size() - 4);
  core::StateReader cut(cut_bytes);
  StreamSequences partial;
  EXPECT_TRUE(partial.LoadLast(&cut) && cut.Get(&between));
  EXPECT_FALSE(partial.LoadRecent(&cut));
}

TEST(StreamSequencesTest, DigestsDifferForDifferentBytesAndAgreeAcrossPieces) {
  MessageDigest whole, pieces, other;
  whole.Add("odometry 1");
  pieces.Add("odo");
  pieces.Add("metry 1");
  other.Add("odometry 2");
  EXPECT_EQ(whole.value(), pieces.value());
  EXPECT_NE(whole.value(), other.value());
  EXPECT_NE(MessageDigest().value(), 0u);
}

}  // namespace
}  // namespace rsp::server
