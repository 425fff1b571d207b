#include "core/filter/random.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace rsp::core {

double Uniform01(Random& random) {
  return (static_cast<double>(random() >> 11) + 0.5) / 9007199254740992.0;  // 53 bits.
}

double StandardNormal(Random& random) {
  // Marsaglia's polar method on 53-bit uniforms: portable, so a seed means the same run anywhere.
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  while (true) {
    const double u = 2.0 * static_cast<double>(random() >> 11) * kScale - 1.0;
    const double v = 2.0 * static_cast<double>(random() >> 11) * kScale - 1.0;
    const double s = u * u + v * v;
    if (s > 0.0 && s < 1.0) return u * std::sqrt(-2.0 * std::log(s) / s);
  }
}

Eigen::Vector2d SampleGaussian(const Eigen::Matrix2d& covariance, Random& random) {
  // Cholesky by hand so that a singular (PSD) covariance still samples.
  const double a = std::sqrt(std::max(covariance(0, 0), 0.0));
  const double b = a > 0.0 ? covariance(1, 0) / a : 0.0;
  const double c = std::sqrt(std::max(covariance(1, 1) - b * b, 0.0));
  const double n0 = StandardNormal(random), n1 = StandardNormal(random);
  return {a * n0, b * n0 + c * n1};
}

Eigen::Vector3d SampleGaussian(const Eigen::Matrix3d& covariance, Random& random) {
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(covariance);
  Eigen::Vector3d n(StandardNormal(random), StandardNormal(random), StandardNormal(random));
  const Eigen::Vector3d d = ldlt.vectorD().cwiseMax(0.0).cwiseSqrt();
  Eigen::Vector3d y = ldlt.matrixL() * d.cwiseProduct(n);
  return ldlt.transpositionsP().transpose() * y;
}

}  // namespace rsp::core
