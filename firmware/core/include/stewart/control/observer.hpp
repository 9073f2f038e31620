// Per-leg velocity observer from quantized encoder lengths: a discrete double integrator driven
// by the model's predicted leg acceleration, corrected by each measurement with gains that put
// both error poles at z = exp(-omega_o T). Because the acceleration comes from the model, a
// trajectory followed as predicted is estimated without lag; a model error shows up as a lag of
// about 2 / omega_o (docs/control.md).
#pragma once

#include "stewart/model/types.hpp"

namespace stewart::control {

using model::Vec6;

struct ObserverGains {
  double k_position = 0;     ///< k1 = 1 - p^2 [-] (without the disturbance state)
  double k_velocity = 0;     ///< k2 = (1 - p)^2 / T [1/s]
  double k_disturbance = 0;  ///< k3 [1/s^2]; 0: no disturbance state
};

/// Gains for error poles at p = exp(-omega_o T) (double), period T [s]; with omega_d > 0 a third
/// state, a constant leg acceleration the model does not know (a payload, an inertia error, a
/// steady force), with its error pole at exp(-omega_d T) (Ackermann's formula on the triple
/// integrator; docs/control.md "Disturbance observer").
ObserverGains observerGains(double omega_o_rad_s, double period_s, double omega_d_rad_s = 0.0);

class LegObserver {
 public:
  LegObserver() = default;
  LegObserver(const ObserverGains& gains, double period_s) : g_(gains), T_(period_s) {}
  /// Starts at rest at the measured lengths [m].
  void reset(const Vec6& L_m);
  /// Corrects the a-priori estimate with the measurement of this SYNC [m]; with
  /// `hold_disturbance` the disturbance estimate keeps its value.
  void correct(const Vec6& L_measured_m, bool hold_disturbance = false);
  /// Propagates one period with the leg accelerations [m/s^2] the model predicts over it (plus
  /// the estimated disturbance).
  void predict(const Vec6& Lddot_m_s2);
  /// The same over `periods` periods at once, with the same accelerations held: the closed form
  /// of `periods` predict() calls (equal to them to rounding; one call's arithmetic for 1), so
  /// that its cost does not grow with a stall's length.
  void predictOver(const Vec6& Lddot_m_s2, int periods);
  const Vec6& length() const { return L_; }     ///< [m]
  const Vec6& velocity() const { return Ld_; }  ///< [m/s]
  /// The estimated unmodelled leg acceleration [m/s^2] (zero without the disturbance state).
  const Vec6& disturbance() const { return D_; }

 private:
  ObserverGains g_;
  double T_ = 0;
  Vec6 L_ = Vec6::Zero(), Ld_ = Vec6::Zero(), D_ = Vec6::Zero();
};

}  // namespace stewart::control
