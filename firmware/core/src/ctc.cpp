// The CTC step (ctc.hpp; docs/control.md explains the prediction).
#include "stewart/control/ctc.hpp"

#include <Eigen/LU>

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
      observer_(observerGains(config.observer_omega_rad_s, config.period_s), config.period_s) {}

void CtcController::start(const Vec6& L_measured_m, const Vec6& pose_guess,
                          const Vec6& initial_force_N) {
  observer_.reset(L_measured_m);
  // At rest at the guess: the state the first tick predicts from.
  pose_next_ = pose_guess;
  model::computeDynamics(model_, pose_guess, Vec6::Zero(), d_, model::DynamicsParts::kTaskSpace);
  force_in_flight_ = initial_force_N;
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

CtcOutput CtcController::step(const Vec6& L_measured_m, double t_k_s, const Trajectory& reference) {
  CtcOutput out;
  const double T = cfg_.period_s;
  // 1. Velocity: correct the observer with this SYNC's lengths.
  observer_.correct(L_measured_m);
  out.Ldot_est_m_s = observer_.velocity();
  // 2. Predict to SYNC k+1 with the force in flight (sent last cycle, acting from this SYNC):
  //    Lddot = A^-1 (f_in_flight - B), with the dynamics the last tick evaluated at the state it
  //    predicted for this SYNC (d_), which the measurement has only corrected by the observer's
  //    innovation: no second evaluation at the corrected state (docs/control.md "One tick").
  //    That force was A w + B there unless a limit cut it, so Lddot = w, plus A^-1 of the cut.
  Vec6 Lddot_now;
  if (!w_valid_) {
    d_.J_llt.compute(d_.J);
    Lddot_now = model::jointAccelerations(d_, force_in_flight_);
  } else if (force_in_flight_ != f_law_last_) {
    d_.J_llt.compute(d_.J);
    const Vec6 cut = force_in_flight_ - f_law_last_;
    Lddot_now = w_last_ + d_.kin.H.transpose() * d_.J_llt.solve(d_.kin.H * cut);
  } else {
    Lddot_now = w_last_;
  }
  const Vec6 L_now = observer_.length(), Ld_now = observer_.velocity();
  observer_.predict(Lddot_now);  // the a-priori estimate for the next SYNC
  const Vec6 L_next = cfg_.predict ? observer_.length() : L_now;
  const Vec6 Ld_next = cfg_.predict ? observer_.velocity() : Ld_now;
  out.L_pred_m = L_next;
  // 3. The only FK: the pose at k+1 (where the new force will act), warm-started one period
  //    on from the last prediction along its twist. A failure is reported, never replaced.
  Vec6 guess = pose_next_;
  guess.head<3>() += T * d_.twist.head<3>();
  guess.tail<3>() += T * model::angleRates(d_.kin.E, d_.twist.tail<3>());
  const model::FkResult fk =
      model::forwardKinematics(model_, L_next, guess, cfg_.fk, d_.kin, &jac_inv_);
  out.fk_iterations = fk.iterations;
  if (!fk.converged()) {
    out.status = CtcStatus::kFkFailed;
    // The next start() re-evaluates; until then predict from where the last success was.
    model::computeDynamics(model_, pose_next_, d_.twist, d_, model::DynamicsParts::kTaskSpace);
    w_valid_ = false;
    return out;
  }
  pose_next_ = fk.pose;
  // The measured pose now, one Newton step back from k+1 to the measured lengths: its error is
  // of second order in the one-period motion (below 1 nm on the circle's 60 um per period).
  out.pose = fk.pose + jac_inv_ * (L_measured_m - L_next);
  // 4. The one dynamics evaluation: J, eta and (dH/dt)^T twist at k+1, on FK's kinematics.
  const Vec6 twist_next = solveHT(Ld_next);
  model::computeTaskSpaceTerms(model_, twist_next, d_);
  d_.parts = model::DynamicsParts::kTaskSpace;
  // 5. The reference at t_{k+1} in leg space (kinematics only): L_d, Ldot_d = H^T v_d,
  //    Lddot_d = H^T a_d + Hdot^T v_d.
  const Reference ref = reference.at(t_k_s + T);
  model::inverseKinematics(model_, ref.pose, ref_kin_);
  Vec6 Ld_d, Hdot_T_twist_d;
  model::legRates(ref_kin_, ref.twist, Ld_d, Hdot_T_twist_d);
  const Vec6& L_d = ref_kin_.L;
  const Vec6 Ldd_d = ref_kin_.H.transpose() * ref.twist_dot + Hdot_T_twist_d;
  out.L_ref_m = L_d;
  // 6. The law, f = A w + B = H^-1 (J H^-T (w - Hdot^T twist) + eta), as products and solves
  //    with FK's inverse (A and B are never formed).
  const Vec6 w = Ldd_d + cfg_.gains.kp * (L_d - L_next) + cfg_.gains.kd * (Ld_d - Ld_next);
  const Vec6 twist_dot = solveHT(w - d_.Hdot_T_twist);
  const Vec6 f = solveH(d_.J * twist_dot + d_.eta);
  if (!f.allFinite()) {
    out.status = CtcStatus::kNonFinite;
    w_valid_ = false;
    return out;
  }
  w_last_ = w;
  f_law_last_ = f;
  w_valid_ = true;
  // 7. Output checks: rate limit, then the force limit.
  const double df_max = cfg_.max_force_rate_N_per_s * T;
  const Vec6 lo = force_in_flight_ - Vec6::Constant(df_max);
  const Vec6 hi = force_in_flight_ + Vec6::Constant(df_max);
  const Vec6 f_rate = f.cwiseMax(lo).cwiseMin(hi);
  const Vec6 f_out =
      f_rate.cwiseMax(Vec6::Constant(-cfg_.max_force_N)).cwiseMin(Vec6::Constant(cfg_.max_force_N));
  out.saturated = (f_out - f).cwiseAbs().maxCoeff() > 0.0;
  out.force_N = f_out;
  force_in_flight_ = f_out;
  return out;
}

}  // namespace stewart::control
