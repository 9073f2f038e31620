// Continuous algebraic Riccati equation A^T P + P A - P B R^-1 B^T P + Q = 0, solved by the
// matrix-sign-function iteration on the Hamiltonian (Roberts 1971, Byers' determinant scaling).
// Used at start-up to derive LQR gains from config, never on the control tick.
#pragma once

#include <Eigen/Core>
#include <optional>

namespace stewart::control {

struct CareOptions {
  int max_iterations = 100;
  double tolerance = 1e-13;  ///< relative change of the sign iterate that ends the iteration
};

/// The stabilizing solution P (symmetric, A - B R^-1 B^T P Hurwitz) for A (n x n), B (n x m),
/// Q (n x n), R (m x m), or nullopt when the iteration fails (the Hamiltonian has eigenvalues on
/// the imaginary axis: (A, B) not stabilizable or (A, Q) not detectable) or the sizes disagree.
/// Dynamic sizes, compiled once (riccati.cpp): fixed-size instantiations of the LU and QR of the
/// 2n x 2n Hamiltonian took minutes of compile time per size and bought nothing at start-up.
std::optional<Eigen::MatrixXd> solveCare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                         const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                         const CareOptions& opt = {});

/// The same for fixed sizes: N states, M inputs.
template <int N, int M>
std::optional<Eigen::Matrix<double, N, N>> solveCare(const Eigen::Matrix<double, N, N>& A,
                                                     const Eigen::Matrix<double, N, M>& B,
                                                     const Eigen::Matrix<double, N, N>& Q,
                                                     const Eigen::Matrix<double, M, M>& R,
                                                     const CareOptions& opt = {}) {
  const auto P = solveCare(Eigen::MatrixXd(A), Eigen::MatrixXd(B), Eigen::MatrixXd(Q),
                           Eigen::MatrixXd(R), opt);
  if (!P) return std::nullopt;
  return Eigen::Matrix<double, N, N>(*P);
}

}  // namespace stewart::control
