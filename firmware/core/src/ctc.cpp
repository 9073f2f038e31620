// The CTC step (ctc.hpp; docs/control.md explains the prediction).
#include "stewart/control/ctc.hpp"

#include <Eigen/LU>
#include <cmath>

namespace stewart::control {

const char* toString(CtcStatus s) {
  switch (s) {
    case CtcStatus::kOk: return "ok";
    case CtcStatus::kFkFailed: return "forward kinematics failed";
    case CtcStatus::kNonFinite: return "non-finite force";
  }
  return "unknown";
}

CtcController::CtcController(const model::Model& nominal, const CtcConfig& config)
    : model_(nominal),
      cfg_(config),
      observer_(observerGains(config.observer_omega_rad_s, config.period_s,
                              config.disturbance_omega_rad_s),
                config.period_s) {
  const double tau = config.actuator_time_constant_s, T = config.period_s;
  lag_decay_ = tau > 0.0 ? std::exp(-T / tau) : 0.0;
  lag_mean_ = tau > 0.0 ? tau / T * (1.0 - lag_decay_) : 0.0;
}

void CtcController::start(const Vec6& L_measured_m, const Vec6& pose_guess,
                          const Vec6& initial_force_N) {
  observer_.reset(L_measured_m);
  // At rest at the guess: the state the first tick predicts from.
  pose_mid_ = pose_guess;
  model::computeDynamics(model_, pose_guess, Vec6::Zero(), d_, model::DynamicsParts::kTaskSpace);
  // In flight and reached: the actuator at rest at that force.
  cmd_in_flight_ = actuator_start_ = mean_in_flight_ = initial_force_N;
  w_valid_ = false;
}

Vec6 CtcController::solveHT(const Vec6& b) const {
  Vec6 x = jac_inv_ * b;
  x.tail<3>() = d_.kin.E * x.tail<3>().eval();
  return x;
}

Vec6 CtcController::solveH(const Vec6& b) const {
  Vec6 y = b;
  y.tail<3>() = d_.kin.E.transpose() * b.tail<3>();
  return jac_inv_.transpose() * y;
}

Vec6 CtcController::coast(int periods) {
  // The period's leg accelerations held on: the prediction's own model of the period, which
  // the loop has been realising (with the model's error the feedback removes, and no
  // disturbance estimate in the guest's settings). Measured against the nominal model's forward
  // dynamics under the force in flight, which is closer to the physics of a free flight but
  // carries the model's bias without the disturbance observer, it gave the next commands the
  // smaller jumps: after 3 missed periods at 50 Hz no force-limited cycle against one
  // (`stewart-sil --stall 1.7:3:3456`, docs/control.md "Stalls").
  // Closed form, not a loop over the periods: the accelerations, the twist and E are held over
  // the gap, so its cost is one period's whatever the stall's length (the tick's instruction
  // count has a fixed worst case, docs/compute-budget.md).
  const double gap_s = static_cast<double>(periods) * cfg_.period_s;
  observer_.predictOver(Lddot_predicted_, periods);
  pose_mid_.head<3>() += gap_s * d_.twist.head<3>();
  pose_mid_.tail<3>() += gap_s * model::angleRates(d_.kin.E, d_.twist.tail<3>());
  return observer_.length();
}

CtcOutput CtcController::step(const Vec6& L_measured_m, double t_k_s, const Trajectory& reference) {
  CtcOutput out;
  const double T = cfg_.period_s;
  // 1. Velocity: correct the observer with this SYNC's lengths.
  observer_.correct(L_measured_m, hold_disturbance_);
  out.Ldot_est_m_s = observer_.velocity();
  out.disturbance_m_s2 = observer_.disturbance();
  // 2. Predict to SYNC k+1 with the force in flight (sent last cycle, acting from this SYNC):
  //    Lddot = A^-1 (f_in_flight - B), with the dynamics the last tick evaluated at the state it
  //    predicted for this SYNC (d_), which the measurement has only corrected by the observer's
  //    innovation: no second evaluation at the corrected state (docs/control.md "One tick").
  //    That force was A w + B there unless a limit cut it, so Lddot = w, plus A^-1 of the cut.
  //    With the actuator's lag modelled, "the force" is its mean over the period.
  Vec6 Lddot_now;
  if (!w_valid_) {
    d_.J_llt.compute(d_.J);
    Lddot_now = model::jointAccelerations(d_, mean_in_flight_);
  } else if (limited_last_) {  // unlimited, the mean equals f_law (to rounding)
    d_.J_llt.compute(d_.J);
    const Vec6 cut = mean_in_flight_ - f_law_last_;
    Lddot_now = w_model_last_ + d_.kin.H.transpose() * d_.J_llt.solve(d_.kin.H * cut);
  } else {
    Lddot_now = w_model_last_;
  }
  const Vec6 L_now = observer_.length(), Ld_now = observer_.velocity();
  observer_.predict(Lddot_now);  // the a-priori estimate for the next SYNC
  Lddot_predicted_ = Lddot_now;
  const Vec6 L_next = cfg_.predict ? observer_.length() : L_now;
  const Vec6 Ld_next = cfg_.predict ? observer_.velocity() : Ld_now;
  out.L_pred_m = L_next;
  // The new force acts over [t_k+1, t_k+2] as a constant: the law is evaluated at the middle of
  // that interval, t_m = t_k+1 + T/2, where a constant force's effect is the interval's mean to
  // second order (evaluated at t_k+1 instead, the drift of A^-1 (f - B) and of the reference's
  // acceleration over the period left 1.6 um rms on the circle with ideal sensing and force;
  // docs/control.md "Where the law is evaluated"). The state at t_m under the last tick's w
  // (the point where A and B are evaluated; second order in the change of w):
  const Vec6 L_mid =
      w_valid_ ? (L_next + 0.5 * T * Ld_next + 0.125 * T * T * w_last_).eval() : L_next;
  const Vec6 Ld_mid = w_valid_ ? (Ld_next + 0.5 * T * w_last_).eval() : Ld_next;
  // 3. The only FK: the pose at t_m, warm-started one period on from the last one along its
  //    twist, its first step taken with the last tick's inverse (one period of motion back, no
  //    factorisation at the guess). A failure is reported, never replaced.
  Vec6 guess = pose_mid_;
  guess.head<3>() += T * d_.twist.head<3>();
  guess.tail<3>() += T * model::angleRates(d_.kin.E, d_.twist.tail<3>());
  const model::FkResult fk = model::forwardKinematics(model_, L_mid, guess, cfg_.fk, d_.kin,
                                                      &jac_inv_, w_valid_ ? &jac_inv_ : nullptr);
  out.fk_iterations = fk.iterations;
  if (!fk.converged()) {
    out.status = CtcStatus::kFkFailed;
    // The next start() re-evaluates; until then predict from where the last success was.
    model::computeDynamics(model_, pose_mid_, d_.twist, d_, model::DynamicsParts::kTaskSpace);
    w_valid_ = false;
    return out;
  }
  pose_mid_ = fk.pose;
  // The measured pose now, one Newton step back from t_m to the measured lengths: its error is
  // of second order in the 1.5 periods of motion (about 1 nm on the circle's 90 um).
  out.pose = fk.pose + jac_inv_ * (L_measured_m - L_mid);
  // 4. The one dynamics evaluation: J, eta and (dH/dt)^T twist at t_m, on FK's kinematics.
  const Vec6 twist_mid = solveHT(Ld_mid);
  model::computeTaskSpaceTerms(model_, twist_mid, d_);
  d_.parts = model::DynamicsParts::kTaskSpace;
  // 5. The reference at t_m in leg space (kinematics only): L_d, Ldot_d = H^T v_d,
  //    Lddot_d = H^T a_d + Hdot^T v_d.
  const Reference ref = reference.at(t_k_s + 1.5 * T);
  model::inverseKinematics(model_, ref.pose, ref_kin_);
  Vec6 Ld_d, Hdot_T_twist_d;
  model::legRates(ref_kin_, ref.twist, Ld_d, Hdot_T_twist_d);
  const Vec6& L_d = ref_kin_.L;
  const Vec6 Ldd_d = ref_kin_.H.transpose() * ref.twist_dot + Hdot_T_twist_d;
  // 6. The law on the errors at t_m, implicit in w (the state at t_m depends on it: L_m = L_1 +
  //    T/2 V_1 + T^2/8 w, V_m = V_1 + T/2 w), solved for w per leg:
  //    w = (Lddot_d + K_P (L_d - L_1 - T/2 V_1) + K_D (Ldot_d - V_1)) / (1 + K_P T^2/8 + K_D T/2),
  //    then f = A w + B = H^-1 (J H^-T (w - Hdot^T twist) + eta) with FK's inverse (A and B are
  //    never formed).
  const double kp = cfg_.gains.kp, kd = cfg_.gains.kd;
  const Vec6 w = (Ldd_d + kp * (L_d - L_next - 0.5 * T * Ld_next) + kd * (Ld_d - Ld_next)) /
                 (1.0 + kp * T * T / 8.0 + kd * T / 2.0);
  // The model is asked for w less the disturbance the observer sees (zero without it).
  const Vec6 w_model = w - observer_.disturbance();
  const Vec6 twist_dot = solveHT(w_model - d_.Hdot_T_twist);
  const Vec6 f = solveH(d_.J * twist_dot + d_.eta);
  if (!f.allFinite()) {
    out.status = CtcStatus::kNonFinite;
    w_valid_ = false;
    return out;
  }
  w_last_ = w;
  w_model_last_ = w_model;
  f_law_last_ = f;
  w_valid_ = true;
  // The reference at the next SYNC, for the record (the tracking error the report shows).
  out.pose_ref = reference.at(t_k_s + T).pose;
  out.L_ref_m = model::legLengths(model_, out.pose_ref);
  // 7. Through the actuator's lag: the drive's force follows its target as a first-order lag
  //    (CtcConfig::actuator_time_constant_s), starting the period at a_1 (what it reached under
  //    the command in flight); the command whose mean over the period is f:
  //    mean = f_cmd + (a_1 - f_cmd) c, c = (tau/T)(1 - exp(-T/tau)), so
  //    f_cmd = (f - c a_1) / (1 - c). Without a lag (tau = 0) f_cmd = f.
  const Vec6 a_1 = cmd_in_flight_ + (actuator_start_ - cmd_in_flight_) * lag_decay_;
  const Vec6 f_cmd = (f - lag_mean_ * a_1) / (1.0 - lag_mean_);
  // 8. Output checks on the command: rate limit, then the force limit.
  const double df_max = cfg_.max_force_rate_N_per_s * T;
  const Vec6 lo = cmd_in_flight_ - Vec6::Constant(df_max);
  const Vec6 hi = cmd_in_flight_ + Vec6::Constant(df_max);
  const Vec6 f_rate = f_cmd.cwiseMax(lo).cwiseMin(hi);
  const Vec6 f_limited =
      f_rate.cwiseMax(Vec6::Constant(-cfg_.max_force_N)).cwiseMin(Vec6::Constant(cfg_.max_force_N));
  out.saturated = !hold_force_ && (f_limited - f_cmd).cwiseAbs().maxCoeff() > 0.0;
  // Held: the command in flight goes on; to the prediction that is a cut like a limit's.
  const Vec6 f_out = hold_force_ ? cmd_in_flight_ : f_limited;
  limited_last_ = (f_out - f_cmd).cwiseAbs().maxCoeff() > 0.0;
  out.force_N = f_out;
  actuator_start_ = a_1;
  cmd_in_flight_ = f_out;
  mean_in_flight_ = f_out + (a_1 - f_out) * lag_mean_;
  return out;
}

}  // namespace stewart::control
