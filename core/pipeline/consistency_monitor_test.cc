#include "core/pipeline/consistency_monitor.h"

#include <gtest/gtest.h>

#include <random>

namespace rsp::core {
namespace {

// Scans of three whitened innovations each, drawn N(0, scale^2 I) plus a bias.
void Feed(ConsistencyMonitor* monitor, int scans, double scale, Eigen::Vector2d bias = {0, 0},
          int rejected_per_scan = 0, uint64_t seed = 3) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int s = 0; s < scans; ++s) {
    std::vector<Eigen::Vector2d> whitened;
    for (int k = 0; k < 3; ++k) {
      whitened.push_back(bias + scale * Eigen::Vector2d(normal(rng), normal(rng)));
    }
    monitor->AddScan(whitened, rejected_per_scan);
  }
}

TEST(ConsistencyMonitorTest, HonestInnovationsAreConsistentAfterWarmingUp) {
  ConsistencyMonitor monitor({});
  Feed(&monitor, 3, 1.0);
  EXPECT_EQ(monitor.report().state, HealthState::kConsistent);
  EXPECT_NE(monitor.report().reason.find("warming up"), std::string::npos);
  Feed(&monitor, 100, 1.0);
  const ConsistencyReport& report = monitor.report();
  EXPECT_EQ(report.state, HealthState::kConsistent) << report.reason;
  EXPECT_EQ(report.nis_samples, 100);
  EXPECT_NEAR(report.nis_mean, 2.0, 0.5);
  EXPECT_LT(report.nis_lower, 2.0);
  EXPECT_GT(report.nis_upper, 2.0);
  EXPECT_EQ(report.rejected_share, 0.0);
}

// A NaN or Inf in the estimate is a diverged filter, at once, though no innovation says so.
TEST(ConsistencyMonitorTest, ANonFiniteEstimateIsDivergedAtOnce) {
  ConsistencyMonitor monitor({});
  Feed(&monitor, 100, 1.0);
  ASSERT_EQ(monitor.report().state, HealthState::kConsistent);
  monitor.AddScan({}, 0, /*finite=*/false);
  EXPECT_EQ(monitor.report().state, HealthState::kDiverged);
  EXPECT_NE(monitor.report().reason.find("not finite"), std::string::npos)
      << monitor.report().reason;
}

TEST(ConsistencyMonitorTest, OverconfidenceBiasAndRejectionsAreNamed) {
  ConsistencyMonitor overconfident({});
  Feed(&overconfident, 50, 1.6);  // NIS about 5: above the 99 % bound, below 5x.
  EXPECT_EQ(overconfident.report().state, HealthState::kDegraded);
  EXPECT_NE(overconfident.report().reason.find("above"), std::string::npos);

  ConsistencyMonitor far_off({});
  Feed(&far_off, 50, 4.0);  // NIS about 32.
  EXPECT_EQ(far_off.report().state, HealthState::kDiverged);

  ConsistencyMonitor biased({});
  Feed(&biased, 50, 1.0, {0.0, 0.7});
  EXPECT_EQ(biased.report().state, HealthState::kDegraded);
  EXPECT_NE(biased.report().reason.find("bearing innovations biased"), std::string::npos);

  ConsistencyMonitor rejecting({});
  Feed(&rejecting, 50, 1.0, {0, 0}, /*rejected_per_scan=*/1);  // 25 %.
  EXPECT_EQ(rejecting.report().state, HealthState::kDegraded);
  Feed(&rejecting, 50, 1.0, {0, 0}, /*rejected_per_scan=*/4);  // 57 %.
  EXPECT_EQ(rejecting.report().state, HealthState::kDiverged);
  EXPECT_NE(rejecting.report().reason.find("sightings of mapped landmarks rejected"),
            std::string::npos);
  EXPECT_EQ(rejecting.report().state_changes, 2);
  // Matches again: the window forgets the rejections.
  Feed(&rejecting, 50, 1.0);
  EXPECT_EQ(rejecting.report().state, HealthState::kConsistent) << rejecting.report().reason;
}

TEST(ConsistencyMonitorTest, AWorseStateIsTakenAtOnceABetterOneAfterSettling) {
  ConsistencyOptions options;
  options.window = 20;
  options.min_samples = 5;
  options.settle_scans = 4;
  ConsistencyMonitor monitor(options);
  Feed(&monitor, 10, 1.0, {0, 0}, /*rejected_per_scan=*/3);  // 50 % rejected: at once.
  ASSERT_EQ(monitor.report().state, HealthState::kDiverged);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  int scans = 0;
  while (monitor.report().state == HealthState::kDiverged && scans < 100) {
    monitor.AddScan({{normal(rng), normal(rng)}, {normal(rng), normal(rng)}, {0.1, -0.2}}, 0);
    ++scans;
    if (monitor.report().state == HealthState::kDiverged) {
      EXPECT_NE(monitor.report().reason.find("settling"), std::string::npos)
          << monitor.report().reason;
    }
  }
  // The windows forget the rejections after a few scans; then four more scans must agree.
  EXPECT_LT(scans, 100);
  EXPECT_GE(scans, options.settle_scans);
  EXPECT_EQ(monitor.report().state_changes, 2);  // Diverged, then better once settled.
}

TEST(ConsistencyMonitorTest, SavesAndLoadsItsWindows) {
  ConsistencyMonitor monitor({});
  Feed(&monitor, 40, 1.0, {0, 0}, 1);
  monitor.CountRecovery();
  StateWriter out;
  monitor.SaveState(&out);
  const std::string bytes = out.Take();
  ConsistencyMonitor loaded({});
  StateReader in(bytes);
  ASSERT_TRUE(loaded.LoadState(&in));
  EXPECT_EQ(loaded.report().reason, monitor.report().reason);
  EXPECT_EQ(loaded.report().recoveries, 1);
  EXPECT_EQ(loaded.report().nis_mean, monitor.report().nis_mean);
  Feed(&monitor, 5, 2.0);
  Feed(&loaded, 5, 2.0);
  EXPECT_EQ(loaded.report().nis_mean, monitor.report().nis_mean);
  const std::string half = bytes.substr(0, bytes.size() / 2);  // The reader keeps a reference.
  StateReader truncated(half);
  EXPECT_FALSE(ConsistencyMonitor({}).LoadState(&truncated));
}

// A revisit that moved the pose far says the map drawn before it was off: DEGRADED, with the
// correction in words, for correction_memory_scans scans; a small one changes nothing. Saved.
TEST(ConsistencyMonitorTest, ALargeCorrectionIsDegradedForAWhile) {
  ConsistencyOptions options;
  options.correction_memory_scans = 50;
  ConsistencyMonitor monitor(options);
  Feed(&monitor, 40, 1.0);
  monitor.AddCorrection(0.3, "a recognised revisit");  // Under degraded_correction_m.
  EXPECT_EQ(monitor.report().state, HealthState::kConsistent) << monitor.report().reason;
  Feed(&monitor, 50, 1.0);  // Past the memory: the 0.3 m is not summed with the next.
  monitor.AddCorrection(2.86, "a recognised revisit");
  EXPECT_EQ(monitor.report().state, HealthState::kDegraded);
  EXPECT_NE(monitor.report().reason.find("a recognised revisit moved the pose 2.86 m"),
            std::string::npos)
      << monitor.report().reason;
  Feed(&monitor, 20, 1.0);
  StateWriter out;
  monitor.SaveState(&out);
  ConsistencyMonitor loaded(options);
  StateReader in(out.bytes());
  ASSERT_TRUE(loaded.LoadState(&in));
  EXPECT_EQ(loaded.report().reason, monitor.report().reason);
  EXPECT_EQ(monitor.report().state, HealthState::kDegraded);
  Feed(&monitor, 40, 1.0);  // 60 scans since: past the memory and settled.
  EXPECT_EQ(monitor.report().state, HealthState::kConsistent) << monitor.report().reason;
  EXPECT_EQ(monitor.report().last_correction_m, 2.86);
}

// Merges that each move the pose less than degraded_correction_m (0.5 m) but together more,
// within correction_memory_scans, are DEGRADED as one large correction; spread wider, they are not.
TEST(ConsistencyMonitorTest, SmallCorrectionsWithinTheMemoryAddUp) {
  ConsistencyOptions options;
  options.correction_memory_scans = 50;
  ConsistencyMonitor monitor(options);
  Feed(&monitor, 40, 1.0);
  monitor.AddCorrection(0.3, "a merge of doubles");
  Feed(&monitor, 60, 1.0);  // Past the memory.
  monitor.AddCorrection(0.3, "a merge of doubles");
  EXPECT_EQ(monitor.report().state, HealthState::kConsistent) << monitor.report().reason;
  Feed(&monitor, 10, 1.0);
  monitor.AddCorrection(0.3, "a merge of doubles");
  EXPECT_EQ(monitor.report().state, HealthState::kDegraded);
  EXPECT_NE(monitor.report().reason.find("a merge of doubles moved the pose 0.60 m 0 scan(s) "
                                         "ago, with the corrections before it"),
            std::string::npos)
      << monitor.report().reason;
  StateWriter out;
  monitor.SaveState(&out);
  ConsistencyMonitor loaded(options);
  StateReader in(out.bytes());
  ASSERT_TRUE(loaded.LoadState(&in));
  EXPECT_EQ(loaded.report().reason, monitor.report().reason);
  for (ConsistencyMonitor* m : {&monitor, &loaded}) {
    Feed(m, 10, 1.0);
    m->AddCorrection(0.3, "a merge of doubles");  // 0.9 m in all now.
    EXPECT_NEAR(m->report().last_correction_m, 0.9, 1e-12);
  }
}

// Honest innovations cannot clear a map whose own geometry says it is wrong: two landmarks
// closer than any two objects the extractors separate are DEGRADED, with the count in words.
TEST(ConsistencyMonitorTest, CrowdedLandmarksAreDegraded) {
  ConsistencyMonitor monitor({});
  Feed(&monitor, 40, 1.0);
  ASSERT_EQ(monitor.report().state, HealthState::kConsistent) << monitor.report().reason;
  MapHealth health;
  health.crowded_pairs = 2;
  health.min_separation_m = 0.3;
  monitor.SetMapHealth(health);
  Feed(&monitor, 1, 1.0);
  EXPECT_EQ(monitor.report().state, HealthState::kDegraded);
  EXPECT_NE(monitor.report().reason.find("2 landmark pair(s) closer than 0.30 m"),
            std::string::npos)
      << monitor.report().reason;
  monitor.SetMapHealth(MapHealth{});
  Feed(&monitor, 10, 1.0);
  EXPECT_EQ(monitor.report().state, HealthState::kConsistent) << monitor.report().reason;
}

TEST(ConsistencyMonitorTest, ValidatesItsOptions) {
  ConsistencyOptions options;
  options.min_samples = options.window + 1;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options = {};
  options.degraded_rejected_share = 0.6;  // Above the diverged share.
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options = {};
  options.confidence = 1.0;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(ConsistencyOptions{}.Validate().ok());
}

}  // namespace
}  // namespace rsp::core
