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
  /// Disturbance observer's error pole at exp(-omega_d T) [rad/s]; 0: none. The law cancels the
  /// estimated unmodelled leg acceleration (zero steady-state error under a constant one).
  double disturbance_omega_rad_s = 0.0;
  double max_force_N = 1500.0;          ///< |f_i| limit (0x6072 x 0x6076)
  double max_force_rate_N_per_s = 2e5;  ///< |df_i/dt| limit of the command
  model::FkOptions fk;
  bool predict = true;  ///< false: no delay compensation (for comparisons only)
  /// The drives' force loop as a first-order lag [s] (0: not modelled): commands are shaped so
  /// the force's mean over each period is the law's.
  double actuator_time_constant_s = 0.0;
};

enum class CtcStatus : std::uint8_t {
  kOk,
  kFkFailed,   ///< FK did not converge: no command, the supervisor must react
  kNonFinite,  ///< the law produced a non-finite force: no command
};
const char* toString(CtcStatus s);

struct CtcOutput {
  CtcStatus status = CtcStatus::kOk;
  Vec6 force_N = Vec6::Zero();           ///< command for the next SYNC (valid only if kOk)
  Vec6 L_ref_m = Vec6::Zero();           ///< reference lengths at the next SYNC [m]
  Vec6 pose_ref = Vec6::Zero();          ///< reference pose at the next SYNC [m, rad]
  Vec6 L_pred_m = Vec6::Zero();          ///< predicted lengths at the next SYNC
  Vec6 Ldot_est_m_s = Vec6::Zero();      ///< estimated leg velocities now
  Vec6 disturbance_m_s2 = Vec6::Zero();  ///< estimated unmodelled leg accelerations now
  Vec6 pose = Vec6::Zero();  ///< measured pose now: one Newton step from the predicted pose
  int fk_iterations = 0;
  bool saturated = false;  ///< a force or rate limit was applied this step (not when held)
};

class CtcController {
 public:
  CtcController(const model::Model& nominal, const CtcConfig& config);
  /// Call once with the first measurement; the force in flight is taken as `initial_force_N`.
  void start(const Vec6& L_measured_m, const Vec6& pose_guess, const Vec6& initial_force_N);
  /// One SYNC: the lengths sampled at t_k [m], the reference trajectory; returns the force to
  /// apply from SYNC k+1. No allocation.
  CtcOutput step(const Vec6& L_measured_m, double t_k_s, const Trajectory& reference);
  /// While held (from the next step on), the disturbance estimate keeps its value instead of
  /// learning from the measurements: for cycles the supervisor doubts (a frozen count would
  /// otherwise read as a disturbance stopping the leg, and the law would push against it).
  void holdDisturbance(bool held) { hold_disturbance_ = held; }
  /// While held (from the next step on), the step returns the command in flight again instead
  /// of the law's (which it still computes, and its prediction takes the difference as a cut):
  /// for a cycle whose lengths the law must not act on, e.g. one implausible by the supervisor's
  /// test. Not reported as saturated.
  void holdForce(bool held) { hold_force_ = held; }
  /// `periods` more periods pass before the next step's SYNC (that SYNC comes late: the
  /// controller missed grid points). The drives keep applying the force in flight until that
  /// SYNC (a drive takes a new target only at a SYNC): the a-priori estimate is carried over the
  /// extra periods with the leg accelerations of the period it was predicted for, and the FK's
  /// warm start with it. Returns the lengths estimated for that SYNC [m]. Only after a step that
  /// returned kOk. No allocation.
  Vec6 coast(int periods);
  const CtcConfig& config() const { return cfg_; }

 private:
  /// H^-1 b and H^-T b at the predicted state, from the FK's inverse of dL/dx = H^T Tm,
  /// Tm = blockdiag(I, E): H^-T b = Tm (dL/dx)^-1 b, H^-1 b = (dL/dx)^-T Tm^T b.
  Vec6 solveHT(const Vec6& b) const;
  Vec6 solveH(const Vec6& b) const;

  const model::Model& model_;
  CtcConfig cfg_;
  LegObserver observer_;
  /// The dynamics at the state predicted for the middle of the next period (J, eta, (dH/dt)^T
  /// twist, and where a limit cut the force J's factorisation): where this tick's force acts,
  /// and next tick what its prediction starts from.
  model::DynamicsData d_;
  model::Mat6 jac_inv_ = model::Mat6::Identity();  ///< (dL/dx)^-1 at d_'s pose (from its FK)
  model::KinematicsData ref_kin_;                  ///< the reference's kinematics
  Vec6 pose_mid_ = Vec6::Zero();                   ///< d_'s pose
  Vec6 cmd_in_flight_ = Vec6::Zero();              ///< the command acting over this period [N]
  Vec6 actuator_start_ = Vec6::Zero();   ///< the actuator's force at this period's start [N]
  Vec6 mean_in_flight_ = Vec6::Zero();   ///< its mean force over this period [N]
  double lag_decay_ = 0, lag_mean_ = 0;  ///< exp(-T/tau) and (tau/T)(1 - exp(-T/tau))
  /// The last tick's w and its force before the limits: at d_'s state that force gives exactly
  /// Lddot = w, the limited one w + A^-1 (f_in_flight - f_law).
  Vec6 w_last_ = Vec6::Zero(), f_law_last_ = Vec6::Zero();
  Vec6 w_model_last_ = Vec6::Zero();     ///< w less the estimated disturbance: what f_law gives
  Vec6 Lddot_predicted_ = Vec6::Zero();  ///< the last prediction's leg accelerations [m/s^2]
  bool w_valid_ = false;
  bool limited_last_ = false;  ///< a limit cut the last command
  bool hold_disturbance_ = false;
  bool hold_force_ = false;
};

}  // namespace stewart::control
