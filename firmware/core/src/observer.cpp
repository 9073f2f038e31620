// The leg velocity observer (observer.hpp).
#include "stewart/control/observer.hpp"

#include <Eigen/LU>
#include <cmath>

namespace stewart::control {

ObserverGains observerGains(double omega_o_rad_s, double period_s, double omega_d_rad_s) {
  const double T = period_s;
  const double p = std::exp(-omega_o_rad_s * T);
  if (!(omega_d_rad_s > 0.0)) return {1.0 - p * p, (1.0 - p) * (1.0 - p) / T, 0.0};
  // x = [L, Ldot, d]: x_k+1 = Phi x_k + Gamma a_k, y = C x. The a-priori error evolves with
  // Phi (I - K C) = Phi - L C, L = Phi K; Ackermann: L = q(Phi) O^-1 e3, O = [C; C Phi; C Phi^2],
  // q(z) = (z - p)^2 (z - p_d).
  const double pd = std::exp(-omega_d_rad_s * T);
  Eigen::Matrix3d Phi;
  Phi << 1.0, T, 0.5 * T * T, 0.0, 1.0, T, 0.0, 0.0, 1.0;
  const Eigen::RowVector3d C(1.0, 0.0, 0.0);
  Eigen::Matrix3d O;
  O.row(0) = C;
  O.row(1) = C * Phi;
  O.row(2) = C * Phi * Phi;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d q = (Phi - p * I) * (Phi - p * I) * (Phi - pd * I);
  const Eigen::Vector3d Lg = q * O.inverse() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d K = Phi.inverse() * Lg;
  return {K(0), K(1), K(2)};
}

void LegObserver::reset(const Vec6& L_m) {
  L_ = L_m;
  Ld_.setZero();
  D_.setZero();
}

void LegObserver::correct(const Vec6& L_measured_m, bool hold_disturbance) {
  const Vec6 innovation = L_measured_m - L_;
  L_ += g_.k_position * innovation;
  Ld_ += g_.k_velocity * innovation;
  if (g_.k_disturbance != 0.0 && !hold_disturbance) D_ += g_.k_disturbance * innovation;
}

void LegObserver::predict(const Vec6& Lddot_m_s2) {
  const Vec6 a = Lddot_m_s2 + D_;
  L_ += T_ * Ld_ + 0.5 * T_ * T_ * a;
  Ld_ += T_ * a;
}

void LegObserver::predictOver(const Vec6& Lddot_m_s2, int periods) {
  const Vec6 a = Lddot_m_s2 + D_;
  const double tau = static_cast<double>(periods) * T_;  // [s]
  L_ += tau * Ld_ + 0.5 * tau * tau * a;
  Ld_ += tau * a;
}

}  // namespace stewart::control
