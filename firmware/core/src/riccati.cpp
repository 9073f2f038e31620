// The CARE by the matrix sign function (riccati.hpp).
#include "stewart/control/riccati.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace stewart::control {

std::optional<Eigen::MatrixXd> solveCare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                         const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                         const CareOptions& opt) {
  const Eigen::Index n = A.rows(), m = B.cols();
  if (n == 0 || A.cols() != n || B.rows() != n || Q.rows() != n || Q.cols() != n || R.rows() != m ||
      R.cols() != m) {
    return std::nullopt;
  }
  const Eigen::MatrixXd G = B * R.ldlt().solve(B.transpose());
  Eigen::MatrixXd Z(2 * n, 2 * n);
  Z << A, -G, -Q, -A.transpose();
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  for (int it = 0; it < opt.max_iterations; ++it) {
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(Z);
    const double det = std::abs(lu.determinant());
    if (!(det > 0.0) || !std::isfinite(det)) return std::nullopt;
    const double c = std::pow(det, -1.0 / (2.0 * static_cast<double>(n)));  // determinant scaling
    const Eigen::MatrixXd next = 0.5 * (c * Z + lu.inverse() / c);
    const double change = (next - Z).norm() / std::max(1.0, Z.norm());
    Z = next;
    if (change < opt.tolerance) {
      // sign(H) = Z; the stable invariant subspace solves [W12; W22 + I] P = -[W11 + I; W21].
      Eigen::MatrixXd lhs(2 * n, n), rhs(2 * n, n);
      lhs << Z.topRightCorner(n, n), Z.bottomRightCorner(n, n) + I;
      rhs << Z.topLeftCorner(n, n) + I, Z.bottomLeftCorner(n, n);
      const Eigen::MatrixXd P = lhs.colPivHouseholderQr().solve(-rhs);
      const Eigen::MatrixXd Ps = 0.5 * (P + P.transpose());
      const Eigen::MatrixXd residual = A.transpose() * Ps + Ps * A - Ps * G * Ps + Q;
      if (!Ps.allFinite() || residual.norm() > 1e-6 * (1.0 + Q.norm() + Ps.norm() * A.norm())) {
        return std::nullopt;
      }
      return Ps;
    }
  }
  return std::nullopt;
}

}  // namespace stewart::control
