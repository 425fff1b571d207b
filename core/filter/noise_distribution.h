#ifndef RSP_CORE_FILTER_NOISE_DISTRIBUTION_H_
#define RSP_CORE_FILTER_NOISE_DISTRIBUTION_H_

#include <memory>

#include "core/common/status.h"
#include "core/filter/random.h"

namespace rsp::core {

// log(2 pi): the normalisation of a bivariate Gaussian's log density.
inline constexpr double kLog2Pi = 1.8378770664093453;

enum class NoiseDistributionType { kGaussian, kStudentT };

struct NoiseDistributionOptions {
  NoiseDistributionType type = NoiseDistributionType::kGaussian;
  double student_t_dof = 4.0;  // Degrees of freedom nu > 2 (finite variance).

  Status Validate() const;
};

// The noise law a particle filter draws process noise from and weighs measurements with
// (the paper's MPF: Gaussian; its section 4.2 suggests other laws against the "sharp
// fluctuations"). Every law is scaled so that a configured sigma or covariance is its actual
// standard deviation or covariance, so switching law keeps the noise level.
class NoiseDistribution {
 public:
  virtual ~NoiseDistribution() = default;
  // One zero-mean, unit-variance draw.
  virtual double Sample(Random& random) const = 0;
  // Log density of a 2-D residual whose covariance is S, given its squared Mahalanobis
  // distance under S and log det S.
  virtual double LogDensity2(double distance2, double log_det_S) const = 0;
};

std::unique_ptr<NoiseDistribution> MakeNoiseDistribution(const NoiseDistributionOptions& options);

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_NOISE_DISTRIBUTION_H_
