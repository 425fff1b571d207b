#include "core/filter/noise_distribution.h"

#include <cmath>

namespace rsp::core {

namespace {

class Gaussian : public NoiseDistribution {
 public:
  double Sample(Random& random) const override { return StandardNormal(random); }
  double LogDensity2(double distance2, double log_det_S) const override {
    return -0.5 * (distance2 + log_det_S) - kLog2Pi;
  }
};

// Student's t with nu degrees of freedom, scaled to unit variance: heavy tails, so one
// outlying observation cannot make every particle but one negligible.
class StudentT : public NoiseDistribution {
 public:
  explicit StudentT(double nu)
      : nu_(nu),
        variance_scale_((nu - 2.0) / nu),
        log_normalizer_(std::lgamma((nu + 2.0) / 2.0) - std::lgamma(nu / 2.0) -
                        std::log(nu * 3.14159265358979323846)) {}

  double Sample(Random& random) const override {
    // t = z / sqrt(g / nu), g ~ chi-square(nu) = Gamma(nu / 2, 2) (Marsaglia & Tsang 2000).
    const double chi2 = 2.0 * Gamma(nu_ / 2.0, random);
    return StandardNormal(random) * std::sqrt(variance_scale_ * nu_ / chi2);
  }

  double LogDensity2(double distance2, double log_det_S) const override {
    // Scale matrix S (nu - 2) / nu has covariance S.
    const double scaled2 = distance2 / variance_scale_;
    const double log_det_scale = log_det_S + 2.0 * std::log(variance_scale_);
    return log_normalizer_ - 0.5 * log_det_scale - 0.5 * (nu_ + 2.0) * std::log1p(scaled2 / nu_);
  }

 private:
  static double Gamma(double shape, Random& random) {
    if (shape < 1.0) return Gamma(shape + 1.0, random) * std::pow(Uniform01(random), 1.0 / shape);
    const double d = shape - 1.0 / 3.0, c = 1.0 / std::sqrt(9.0 * d);
    while (true) {
      const double x = StandardNormal(random);
      const double v = std::pow(1.0 + c * x, 3);
      if (v <= 0.0) continue;
      if (std::log(Uniform01(random)) < 0.5 * x * x + d - d * v + d * std::log(v)) return d * v;
    }
  }

  double nu_;
  double variance_scale_;
  double log_normalizer_;
};

}  // namespace

Status NoiseDistributionOptions::Validate() const {
  if (type == NoiseDistributionType::kStudentT &&
      !(student_t_dof > 2.0 && std::isfinite(student_t_dof))) {
    return Status::InvalidArgument("student_t_dof must be > 2 (finite variance), got " +
                                   std::to_string(student_t_dof));
  }
  return Status::Ok();
}

std::unique_ptr<NoiseDistribution> MakeNoiseDistribution(const NoiseDistributionOptions& options) {
  if (options.type == NoiseDistributionType::kStudentT) {
    return std::make_unique<StudentT>(options.student_t_dof);
  }
  return std::make_unique<Gaussian>();
}

}  // namespace rsp::core
