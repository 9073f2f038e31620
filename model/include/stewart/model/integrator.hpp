// Fixed-step RK4 integration of the forward dynamics; the leg forces come from a callable
// `Vec6 forces(double t_s, const DynamicsData& d)` evaluated at every stage (d holds L, Ldot).
#pragma once

#include <Eigen/LU>

#include "stewart/model/dynamics.hpp"

namespace stewart::model {

struct State {
  Vec6 pose = Vec6::Zero();   ///< [m, rad]
  Vec6 twist = Vec6::Zero();  ///< [m/s, rad/s], base frame
};

/// d/dt of the state: pose rate [m/s, rad/s of the XYZ angles] and twist rate.
struct StateRate {
  Vec6 pose_dot = Vec6::Zero();
  Vec6 twist_dot = Vec6::Zero();
};

/// Rate of `state` for leg forces f [N] and external wrench w_ext; `d` must hold
/// computeDynamics() at `state`.
inline StateRate stateRate(const State& state, const Vec6& f, const Vec6& w_ext,
                           const DynamicsData& d) {
  StateRate r;
  r.pose_dot.head<3>() = state.twist.head<3>();
  r.pose_dot.tail<3>() = angleRates(d.kin.E, state.twist.tail<3>());
  r.twist_dot = forwardDynamics(d, f, w_ext);
  return r;
}

/// One classical RK4 step of dt_s. `forces(t_s, d)` -> Vec6 [N] and `wrench(t_s)` -> Vec6 are
/// evaluated at each of the four stages. No allocation.
template <class ForceLaw, class WrenchLaw>
State rk4Step(const Model& model, const State& x, double t_s, double dt_s, ForceLaw&& forces,
              WrenchLaw&& wrench, DynamicsData& d) {
  auto rate = [&](const State& s, double t) {
    computeDynamics(model, s.pose, s.twist, d);
    return stateRate(s, forces(t, d), wrench(t), d);
  };
  auto add = [](const State& s, const StateRate& k, double h) {
    State out;
    out.pose = s.pose + h * k.pose_dot;
    out.twist = s.twist + h * k.twist_dot;
    return out;
  };
  const StateRate k1 = rate(x, t_s);
  const StateRate k2 = rate(add(x, k1, 0.5 * dt_s), t_s + 0.5 * dt_s);
  const StateRate k3 = rate(add(x, k2, 0.5 * dt_s), t_s + 0.5 * dt_s);
  const StateRate k4 = rate(add(x, k3, dt_s), t_s + dt_s);
  State out;
  out.pose =
      x.pose + dt_s / 6.0 * (k1.pose_dot + 2.0 * k2.pose_dot + 2.0 * k3.pose_dot + k4.pose_dot);
  out.twist = x.twist +
              dt_s / 6.0 * (k1.twist_dot + 2.0 * k2.twist_dot + 2.0 * k3.twist_dot + k4.twist_dot);
  return out;
}

/// One RK4 step of dt_s that starts from `d` already holding the evaluation at `x` (the previous
/// step's last one, computeDynamics(model, x.pose, x.twist, d, parts)) and leaves `d` holding it
/// at the returned state: four evaluations per step, each with `parts`. The laws are as for
/// rk4Step(). No allocation.
template <class ForceLaw, class WrenchLaw>
State rk4StepContinuing(const Model& model, const State& x, double t_s, double dt_s,
                        ForceLaw&& forces, WrenchLaw&& wrench, DynamicsParts parts,
                        DynamicsData& d) {
  auto rate = [&](const State& s, double t) { return stateRate(s, forces(t, d), wrench(t), d); };
  auto add = [](const State& s, const StateRate& k, double h) {
    State out;
    out.pose = s.pose + h * k.pose_dot;
    out.twist = s.twist + h * k.twist_dot;
    return out;
  };
  const double h2 = 0.5 * dt_s;
  const StateRate k1 = rate(x, t_s);
  State s = add(x, k1, h2);
  computeDynamics(model, s.pose, s.twist, d, parts);
  const StateRate k2 = rate(s, t_s + h2);
  s = add(x, k2, h2);
  computeDynamics(model, s.pose, s.twist, d, parts);
  const StateRate k3 = rate(s, t_s + h2);
  s = add(x, k3, dt_s);
  computeDynamics(model, s.pose, s.twist, d, parts);
  const StateRate k4 = rate(s, t_s + dt_s);
  State out;
  out.pose =
      x.pose + dt_s / 6.0 * (k1.pose_dot + 2.0 * k2.pose_dot + 2.0 * k3.pose_dot + k4.pose_dot);
  out.twist = x.twist +
              dt_s / 6.0 * (k1.twist_dot + 2.0 * k2.twist_dot + 2.0 * k3.twist_dot + k4.twist_dot);
  computeDynamics(model, out.pose, out.twist, d, parts);
  return out;
}

/// Overload without an external wrench.
template <class ForceLaw>
State rk4Step(const Model& model, const State& x, double t_s, double dt_s, ForceLaw&& forces,
              DynamicsData& d) {
  return rk4Step(
      model, x, t_s, dt_s, std::forward<ForceLaw>(forces),
      [](double) { return Vec6::Zero().eval(); }, d);
}

}  // namespace stewart::model
