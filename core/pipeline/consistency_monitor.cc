#include "core/pipeline/consistency_monitor.h"

#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <cstdio>

#include "core/common/enum_names.h"
#include "core/common/validate.h"

namespace rsp::core {

const char* HealthStateName(HealthState state) {
  static constexpr EnumName<HealthState> kNames[] = {{HealthState::kConsistent, "CONSISTENT"},
                                                     {HealthState::kDegraded, "DEGRADED"},
                                                     {HealthState::kDiverged, "DIVERGED"}};
  return NameOf(kNames, state, "UNKNOWN");
}

Status ConsistencyOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckCount(window, 1, 10000, "consistency.window"));
  RSP_RETURN_IF_ERROR(CheckCount(min_samples, 1, window, "consistency.min_samples"));
  if (!(confidence > 0.5 && confidence < 1.0)) {
    return Status::InvalidArgument("consistency.confidence must be in (0.5, 1)");
  }
  if (!(degraded_rejected_share > 0 && degraded_rejected_share <= diverged_rejected_share &&
        diverged_rejected_share <= 1)) {
    return Status::InvalidArgument(
        "consistency: need 0 < degraded_rejected_share <= diverged_rejected_share <= 1");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(diverged_nis_ratio, "consistency.diverged_nis_ratio"));
  RSP_RETURN_IF_ERROR(CheckPositive(bias_sigmas, "consistency.bias_sigmas"));
  RSP_RETURN_IF_ERROR(CheckCount(settle_scans, 0, 100000, "consistency.settle_scans"));
  RSP_RETURN_IF_ERROR(
      CheckCount(recover_after_rejections, 0, 1000000, "consistency.recover_after_rejections"));
  RSP_RETURN_IF_ERROR(
      CheckCount(recover_after_ambiguous, 0, 1000000, "consistency.recover_after_ambiguous"));
  if (!(ambiguous_agreement >= 0.5 && ambiguous_agreement <= 1.0)) {
    return Status::InvalidArgument("consistency.ambiguous_agreement must be in [0.5, 1]");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(degraded_correction_m, "consistency.degraded_correction_m"));
  return CheckCount(correction_memory_scans, 0, 100000000, "consistency.correction_memory_scans");
}

ConsistencyMonitor::ConsistencyMonitor(const ConsistencyOptions& options) : options_(options) {
  // Boost.Math's quantile is an iterative root find: tabulated once per session.
  const double tail = 0.5 * (1.0 - options_.confidence);
  for (int n = 1; n <= options_.window; ++n) {
    const boost::math::chi_squared law(2.0 * n);
    lower_.push_back(boost::math::quantile(law, tail) / n);
    upper_.push_back(boost::math::quantile(boost::math::complement(law, tail)) / n);
  }
}

void ConsistencyMonitor::AddScan(const std::vector<Eigen::Vector2d>& whitened_innovations,
                                 int rejected, bool finite) {
  finite_ = finite;
  const size_t window = static_cast<size_t>(options_.window);
  for (const Eigen::Vector2d& w : whitened_innovations) {
    innovations_.push_back(w);
    rejected_.push_back(0);
  }
  for (int k = 0; k < rejected; ++k) rejected_.push_back(1);
  report_.rejected_sightings += rejected;
  while (innovations_.size() > window) innovations_.pop_front();
  while (rejected_.size() > window) rejected_.pop_front();
  ++report_.scans_since_correction;
  ++scans_since_any_correction_;
  Judge(/*scan=*/true);
}

void ConsistencyMonitor::AddCorrection(double metres, const std::string& what) {
  // Corrections within the memory add up: many small merges move a map as far as one large one.
  if (scans_since_any_correction_ >= options_.correction_memory_scans) {
    recent_correction_m_ = 0.0;
    recent_corrections_ = 0;
  }
  recent_correction_m_ += std::max(0.0, metres);
  ++recent_corrections_;
  scans_since_any_correction_ = 0;
  if (!(recent_correction_m_ > options_.degraded_correction_m)) return;
  report_.last_correction_m = recent_correction_m_;
  report_.scans_since_correction = 0;
  correction_what_ = what;
  summed_corrections_ = recent_corrections_;
  Judge(/*scan=*/false);
}

void ConsistencyMonitor::Judge(bool scan) {
  ConsistencyReport& r = report_;
  const int n = static_cast<int>(innovations_.size());
  double nis = 0.0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& w : innovations_) {
    nis += w.squaredNorm();
    sum += w;
  }
  int rejected = 0;
  for (const uint8_t flag : rejected_) rejected += flag;
  r.nis_samples = n;
  r.nis_mean = n > 0 ? nis / n : 0.0;
  r.nis_lower = n > 0 ? lower_[n - 1] : 0.0;
  r.nis_upper = n > 0 ? upper_[n - 1] : 0.0;
  r.judged_sightings = static_cast<int>(rejected_.size());
  r.rejected_share = rejected_.empty() ? 0.0 : static_cast<double>(rejected) / rejected_.size();
  r.innovation_mean = n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero();

  char reason[160];
  HealthState state = HealthState::kConsistent;
  const bool judged = r.judged_sightings >= options_.min_samples;
  const bool sampled = n >= options_.min_samples;
  const double bias = sampled ? r.innovation_mean.cwiseAbs().maxCoeff() * std::sqrt(n) : 0.0;
  if (!finite_) {
    state = HealthState::kDiverged;
    std::snprintf(reason, sizeof reason, "the estimate is not finite (NaN or Inf)");
  } else if (judged && r.rejected_share >= options_.diverged_rejected_share) {
    state = HealthState::kDiverged;
    std::snprintf(reason, sizeof reason, "%d of %d sightings of mapped landmarks rejected",
                  rejected, r.judged_sightings);
  } else if (sampled && r.nis_mean > options_.diverged_nis_ratio * 2.0) {
    state = HealthState::kDiverged;
    std::snprintf(reason, sizeof reason, "NIS mean %.1f, %.0f times its expectation 2", r.nis_mean,
                  r.nis_mean / 2.0);
  } else if (r.suspected_doubles > 0) {  // A wrong map that each double's innovations hide.
    state = HealthState::kDegraded;
    std::snprintf(reason, sizeof reason,
                  "%d landmark pair(s) look mapped twice: never seen together, each seen where "
                  "the other was missed",
                  r.suspected_doubles);
  } else if (r.crowded_pairs > 0) {  // Two posts cannot sit that close: one, mapped twice.
    state = HealthState::kDegraded;
    std::snprintf(reason, sizeof reason,
                  "%d landmark pair(s) closer than %.2f m: one object mapped twice, or two the "
                  "extractors cannot tell apart",
                  r.crowded_pairs, r.min_separation_m);
  } else if (!correction_what_.empty() &&
             r.scans_since_correction < options_.correction_memory_scans) {
    state = HealthState::kDegraded;  // The innovations since cannot see a map drawn off.
    std::snprintf(reason, sizeof reason,
                  "%s moved the pose %.2f m %lld scan(s) ago%s: the map drawn before it may be off "
                  "by as much",
                  correction_what_.c_str(), r.last_correction_m,
                  static_cast<long long>(r.scans_since_correction),
                  summed_corrections_ > 1 ? ", with the corrections before it" : "");
  } else if (judged && r.rejected_share >= options_.degraded_rejected_share) {
    state = HealthState::kDegraded;
    std::snprintf(reason, sizeof reason, "%d of %d sightings of mapped landmarks rejected",
                  rejected, r.judged_sightings);
  } else if (sampled && bias > options_.bias_sigmas) {  // Before the NIS: it says more.
    state = HealthState::kDegraded;
    const bool range = std::abs(r.innovation_mean.x()) >= std::abs(r.innovation_mean.y());
    std::snprintf(reason, sizeof reason, "%s innovations biased %+.1f standard errors",
                  range ? "range" : "bearing",
                  (range ? r.innovation_mean.x() : r.innovation_mean.y()) * std::sqrt(n));
  } else if (sampled && r.nis_mean > r.nis_upper) {
    state = HealthState::kDegraded;
    std::snprintf(reason, sizeof reason, "NIS mean %.2f above its %.0f %% bound %.2f", r.nis_mean,
                  100 * options_.confidence, r.nis_upper);
  } else if (!sampled) {
    std::snprintf(reason, sizeof reason, "warming up: %d of %d matched observations", n,
                  options_.min_samples);
  } else if (r.nis_mean < r.nis_lower) {
    std::snprintf(reason, sizeof reason, "conservative: NIS mean %.2f below its bound %.2f",
                  r.nis_mean, r.nis_lower);
  } else {
    std::snprintf(reason, sizeof reason, "NIS mean %.2f within [%.2f, %.2f]", r.nis_mean,
                  r.nis_lower, r.nis_upper);
  }
  if (state < r.state) {  // Better: only once it has held for settle_scans scans.
    if (scan) ++better_scans_;
    if (better_scans_ < options_.settle_scans) {
      r.reason = std::string("settling (") + std::to_string(better_scans_) + " of " +
                 std::to_string(options_.settle_scans) + " scans " + HealthStateName(state) +
                 "): " + reason;
      return;
    }
  }
  better_scans_ = 0;
  if (state != r.state) ++r.state_changes;
  r.state = state;
  r.reason = reason;
}

void ConsistencyMonitor::SaveState(StateWriter* out) const {
  out->Put<uint64_t>(innovations_.size());
  for (const Eigen::Vector2d& w : innovations_) out->PutMatrix(w);
  out->Put<uint64_t>(rejected_.size());
  for (const uint8_t flag : rejected_) out->Put(flag);
  out->Put(static_cast<uint8_t>(report_.state));
  out->Put(report_.state_changes);
  out->Put(report_.rejected_sightings);
  out->Put(report_.recoveries);
  out->Put(better_scans_);
  out->Put(correction_what_);  // Layout 4.
  out->Put(report_.last_correction_m);
  out->Put(report_.scans_since_correction);
  out->Put(recent_correction_m_);  // Layout 5.
  out->Put(recent_corrections_);
  out->Put(scans_since_any_correction_);
  out->Put(summed_corrections_);
}

bool ConsistencyMonitor::LoadState(StateReader* in) {
  uint64_t count = 0;
  if (!in->GetCount(&count, 2 * sizeof(double)) || count > static_cast<uint64_t>(options_.window)) {
    return false;
  }
  innovations_.assign(count, Eigen::Vector2d::Zero());
  for (Eigen::Vector2d& w : innovations_) {
    if (!in->GetMatrix(&w)) return false;
  }
  if (!in->GetCount(&count, 1) || count > static_cast<uint64_t>(options_.window)) return false;
  rejected_.assign(count, 0);
  for (uint8_t& flag : rejected_) {
    if (!in->Get(&flag) || flag > 1) return false;
  }
  uint8_t state = 0;
  if (!in->Get(&state) || state > 2 || !in->Get(&report_.state_changes) ||
      !in->Get(&report_.rejected_sightings) || !in->Get(&report_.recoveries) ||
      !in->Get(&better_scans_) || better_scans_ < 0) {
    return false;
  }
  report_.state = static_cast<HealthState>(state);
  correction_what_.clear();
  report_.last_correction_m = 0.0;
  report_.scans_since_correction = 0;
  if (in->layout() >= 4 && (!in->Get(&correction_what_) || !in->Get(&report_.last_correction_m) ||
                            !in->Get(&report_.scans_since_correction))) {
    return false;
  }
  recent_correction_m_ = report_.last_correction_m;  // Older layouts: the last large one.
  recent_corrections_ = correction_what_.empty() ? 0 : 1;
  summed_corrections_ = recent_corrections_;
  scans_since_any_correction_ = report_.scans_since_correction;
  if (in->layout() >= 5 &&
      (!in->Get(&recent_correction_m_) || !in->Get(&recent_corrections_) ||
       !in->Get(&scans_since_any_correction_) || !in->Get(&summed_corrections_) ||
       recent_corrections_ < 0 || scans_since_any_correction_ < 0)) {
    return false;
  }
  Judge(/*scan=*/false);  // The report from the windows (the state as saved).
  return true;
}

}  // namespace rsp::core
