#ifndef RSP_CORE_PIPELINE_CONSISTENCY_MONITOR_H_
#define RSP_CORE_PIPELINE_CONSISTENCY_MONITOR_H_

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/map/double_landmarks.h"

// Is the estimate still consistent with what the sensor sees? Over a window of recent scans:
//   - the normalized innovation squared (NIS, nu^T S^-1 nu) of the matched observations, whose
//     windowed mean lies within chi-square bounds (2n dof, divided by n) when the filter's
//     covariance is honest; well above them, the filter is overconfident;
//   - the share of sightings of mapped landmarks the gate rejected (known identity outside the
//     gate, or an observation near a landmark that is neither a match nor a new landmark): a
//     heading that drifted past the gate rejects true sightings from then on;
//   - the running mean of the whitened innovations L^-1 nu (S = L L^T): zero-mean with standard
//     error 1/sqrt(n) when unbiased; a systematic range or turn error shows as a bias;
//   - the map's own health (map maintenance's MapHealth): landmarks that look mapped twice make
//     a wrong map that the innovations cannot see (each double is consistent with itself).
// From these, a health state with its reason.
namespace rsp::core {

enum class HealthState { kConsistent, kDegraded, kDiverged };
const char* HealthStateName(HealthState state);  // "CONSISTENT", "DEGRADED", "DIVERGED".

struct ConsistencyOptions {
  int window = 100;                      // Matched observations, and judged sightings, kept.
  int min_samples = 20;                  // Fewer in the window: CONSISTENT, warming up.
  double confidence = 0.99;              // Two-sided, of the windowed NIS bounds.
  double degraded_rejected_share = 0.2;  // Rejected sightings of mapped landmarks: DEGRADED.
  double diverged_rejected_share = 0.5;  // ... DIVERGED.
  double diverged_nis_ratio = 5.0;       // NIS mean this many times its expectation: DIVERGED.
  double bias_sigmas = 5.0;  // A whitened innovation mean this many standard errors: DEGRADED.
  // A worse state is taken at once; a better one only after this many scans in a row judge it
  // so (no flapping at a bound).
  int settle_scans = 5;
  // Recovery: this many sightings of mapped landmarks rejected in a row (scans where matches
  // outnumber rejections end a run) inflate the pose covariance by what their innovations say.
  int recover_after_rejections = 3;
  // The same for association without identities, where the rejected observations must also
  // agree: at least this share of the run's bearing innovations of one sign.
  int recover_after_ambiguous = 12;
  double ambiguous_agreement = 0.8;
  // A recognised revisit or a merge of doubles that moves the pose more than this (m) says the
  // map drawn before it was off by as much: DEGRADED for correction_memory_scans scans after.
  double degraded_correction_m = 0.5;
  int correction_memory_scans = 300;

  Status Validate() const;
};

struct ConsistencyReport {
  HealthState state = HealthState::kConsistent;
  std::string reason = "warming up";
  int nis_samples = 0;     // Matched observations in the window.
  double nis_mean = 0.0;   // Per observation (expectation 2).
  double nis_lower = 0.0;  // The window's bounds at `confidence`, per observation.
  double nis_upper = 0.0;
  int judged_sightings = 0;     // Sightings of mapped landmarks in the window.
  double rejected_share = 0.0;  // Of those, rejected by the gate.
  Eigen::Vector2d innovation_mean = Eigen::Vector2d::Zero();  // Whitened (range, bearing).
  int64_t state_changes = 0;
  int64_t rejected_sightings = 0;  // Over the session.
  int64_t recoveries = 0;          // Pose covariance inflations (the pipeline's recovery).
  int suspected_doubles = 0;       // MapHealth's, as last judged.
  double unseen_share = 0.0;       // Of the landmarks predicted in view, not seen (MapHealth).
  int crowded_pairs = 0;           // Closer than the map's min_separation_m (MapHealth).
  double min_separation_m = 0.0;
  double last_correction_m =
      0.0;  // The last correction over degraded_correction_m (AddCorrection).
  int64_t scans_since_correction = 0;
};

class ConsistencyMonitor {
 public:
  explicit ConsistencyMonitor(const ConsistencyOptions& options);

  // One scan: the whitened innovation of each matched observation (its squared norm is the
  // NIS), and how many sightings of mapped landmarks the gate rejected.
  // `finite`: the estimate (pose and covariance) after the scan holds no NaN or Inf; one that
  // does is DIVERGED at once, whatever the innovations say.
  void AddScan(const std::vector<Eigen::Vector2d>& whitened_innovations, int rejected,
               bool finite = true);
  void CountRecovery() { ++report_.recoveries; }
  // A revisit or a merge moved the pose by `metres`; `what` names it in the reason. The
  // corrections within correction_memory_scans of each other are summed: many small merges
  // move a map as far as one large one.
  void AddCorrection(double metres, const std::string& what);
  // The map's health, judged with the next scan.
  void SetMapHealth(const MapHealth& health) {
    report_.suspected_doubles = health.suspected_doubles;
    report_.unseen_share = health.unseen_share;
    report_.crowded_pairs = health.crowded_pairs;
    report_.min_separation_m = health.min_separation_m;
  }

  const ConsistencyReport& report() const { return report_; }

  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  // Judges the windows; `scan`: after a new scan (counts towards settling), not a reload.
  void Judge(bool scan);

  ConsistencyOptions options_;
  std::vector<double> lower_, upper_;        // NIS-mean bounds for n = 1 .. window.
  std::deque<Eigen::Vector2d> innovations_;  // Whitened, newest last.
  std::deque<uint8_t> rejected_;             // Per judged sighting: 1 if rejected.
  ConsistencyReport report_;
  int better_scans_ = 0;  // Scans in a row that judged a better state than the current one.
  bool finite_ = true;    // The last scan's estimate (not saved: the next scan says it again).
  std::string correction_what_;  // Of the last correction over degraded_correction_m.
  // The corrections within correction_memory_scans of each other, summed.
  double recent_correction_m_ = 0.0;
  int32_t recent_corrections_ = 0;
  int64_t scans_since_any_correction_ = 0;
  int32_t summed_corrections_ = 0;  // In the last one over degraded_correction_m.
};

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_CONSISTENCY_MONITOR_H_
