#ifndef RSP_CORE_FILTER_RANDOM_H_
#define RSP_CORE_FILTER_RANDOM_H_

#include <Eigen/Core>
#include <random>

// Random draws for the particle filters, from algorithms fixed here rather than left to the
// standard library, so that a seed means the same run with every compiler.
namespace rsp::core {

// The one generator type of every filter: same seed and input, bit-identical output.
using Random = std::mt19937_64;

// A uniform draw in the open interval (0, 1).
double Uniform01(Random& random);
// A standard normal draw, the same sequence from the same generator state on every platform
// (std::normal_distribution's algorithm is implementation-defined).
double StandardNormal(Random& random);
// A draw from N(0, covariance) for a 2x2 symmetric positive semi-definite covariance.
Eigen::Vector2d SampleGaussian(const Eigen::Matrix2d& covariance, Random& random);
Eigen::Vector3d SampleGaussian(const Eigen::Matrix3d& covariance, Random& random);

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_RANDOM_H_
