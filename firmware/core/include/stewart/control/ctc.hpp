// Computed Torque Control in leg-length space with one-period-ahead prediction, the portable
// core of the controller: time and measurements are passed in, nothing is read, and step()
// allocates nothing. f = A_hat(L) w + B_hat(L, Ldot), w = Lddot_d + K_P (L_d - L) + K_D (Ldot_d -
// Ldot), with A_hat, B_hat of the nominal model at the state predicted for the next SYNC. One
// tick evaluates one FK and one set of dynamics (docs/control.md "One tick").
#pragma once

#include <cstdint>

#include "stewart/control/gains.hpp"
#include "stewart/control/observer.hpp"
#include "stewart/control/trajectory.hpp"
#include "stewart/model/dynamics.hpp"

namespace stewart::control {

struct CtcConfig {
  double period_s = 0.002;              ///< SYNC period T [s]
  OuterLoopGains gains;                 ///< from pdGains() or lqrGains()
  double observer_omega_rad_s = 200.0;  ///< observer error poles at exp(-omega_o T)
  double max_force_N = 1500.0;          ///< |f_i| limit (0x6072 x 0x6076)
  double max_force_rate_N_per_s = 2e5;  ///< |df_i/dt| limit of the command
  model::FkOptions fk;
  bool predict = true;  ///< false: no delay compensation (for comparisons only)
};

enum class CtcStatus : std::uint8_t {
  kOk,
  kFkFailed,   ///< FK did not converge: no command, the supervisor must react
  kNonFinite,  ///< the law produced a non-finite force: no command
};
const char* toString(CtcStatus s);

struct CtcOutput {
  CtcStatus status = CtcStatus::kOk;
  Vec6 force_N = Vec6::Zero();       ///< command for the next SYNC (valid only if kOk)
  Vec6 L_ref_m = Vec6::Zero();       ///< reference at the next SYNC
  Vec6 L_pred_m = Vec6::Zero();      ///< predicted lengths at the next SYNC
  Vec6 Ldot_est_m_s = Vec6::Zero();  ///< estimated leg velocities now
  Vec6 pose = Vec6::Zero();          ///< measured pose now: one Newton step from the predicted pose
  int fk_iterations = 0;
  bool saturated = false;  ///< a force or rate limit was applied this step
};

class CtcController {
 public:
  CtcController(const model::Model& nominal, const CtcConfig& config);
  /// Call once with the first measurement; the force in flight is taken as `initial_force_N`.
  void start(const Vec6& L_measured_m, const Vec6& pose_guess, const Vec6& initial_force_N);
  /// One SYNC: the lengths sampled at t_k [m], the reference trajectory; returns the force to
  /// apply from SYNC k+1. No allocation.
  CtcOutput step(const Vec6& L_measured_m, double t_k_s, const Trajectory& reference);
  const CtcConfig& config() const { return cfg_; }

 private:
  /// H^-1 b and H^-T b at the predicted state, from the FK's inverse of dL/dx = H^T Tm,
  /// Tm = blockdiag(I, E): H^-T b = Tm (dL/dx)^-1 b, H^-1 b = (dL/dx)^-T Tm^T b.
  Vec6 solveHT(const Vec6& b) const;
  Vec6 solveH(const Vec6& b) const;

  const model::Model& model_;
  CtcConfig cfg_;
  LegObserver observer_;
  /// The dynamics at the state predicted for the next SYNC (J, eta, (dH/dt)^T twist and the
  /// factorisation of J): where this tick's force acts, and next tick the state it starts from.
  model::DynamicsData d_;
  model::Mat6 jac_inv_ = model::Mat6::Identity();  ///< (dL/dx)^-1 at d_'s pose (from its FK)
  model::KinematicsData ref_kin_;                  ///< the reference's kinematics
  Vec6 pose_next_ = Vec6::Zero();                  ///< d_'s pose
  Vec6 force_in_flight_ = Vec6::Zero();
  /// The last tick's w and its force before the limits: at d_'s state that force gives exactly
  /// Lddot = w, the limited one w + A^-1 (f_in_flight - f_law).
  Vec6 w_last_ = Vec6::Zero(), f_law_last_ = Vec6::Zero();
  bool w_valid_ = false;
};

}  // namespace stewart::control
