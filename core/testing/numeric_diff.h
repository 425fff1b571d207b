#ifndef RSP_CORE_TESTING_NUMERIC_DIFF_H_
#define RSP_CORE_TESTING_NUMERIC_DIFF_H_

#include <Eigen/Core>
#include <functional>

#include "core/common/angle.h"

namespace rsp::testing {

// Central-difference Jacobian of f at x. Output rows listed in `angle_rows` are differenced
// through WrapAngle so that a result near +-pi is not torn apart.
inline Eigen::MatrixXd NumericJacobian(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& x,
    std::initializer_list<int> angle_rows = {}, double h = 1e-6) {
  const Eigen::VectorXd f0 = f(x);
  Eigen::MatrixXd J(f0.size(), x.size());
  for (int k = 0; k < x.size(); ++k) {
    Eigen::VectorXd plus = x, minus = x;
    plus(k) += h;
    minus(k) -= h;
    Eigen::VectorXd difference = f(plus) - f(minus);
    for (const int row : angle_rows) difference(row) = core::WrapAngle(difference(row));
    J.col(k) = difference / (2.0 * h);
  }
  return J;
}

}  // namespace rsp::testing

#endif  // RSP_CORE_TESTING_NUMERIC_DIFF_H_
