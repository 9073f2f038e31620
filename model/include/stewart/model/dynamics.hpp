// Full dynamics of the 6-UPS platform with two-part legs, viscous friction and gravity:
// task space J(x) twist_dot + eta(x, twist) = H f + w_ext; joint space A(L) Lddot + B(L, Ldot) = f.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "stewart/model/model.hpp"

namespace stewart::model {

/// What one evaluation computes. kTaskSpace: kinematics, Ldot, J, eta, (dH/dt)^T twist and the
/// factorisation of J, enough for forwardDynamics() (the plant's free motion). kAll adds the
/// factorisation of H and the joint-space A and B (inverseDynamics, jointAccelerations).
enum class DynamicsParts : unsigned char { kTaskSpace, kAll };

/// Workspace of one dynamics evaluation: kinematics plus every named intermediate.
struct DynamicsData {
  DynamicsParts parts = DynamicsParts::kAll;  ///< what the last evaluation filled
  KinematicsData kin;
  Vec6 twist = Vec6::Zero();         ///< the twist evaluated at [m/s, rad/s]
  Vec6 Ldot = Vec6::Zero();          ///< leg velocities [m/s]
  LegVectors s_dot{};                ///< time derivative of s_i [1/s]
  LegVectors omega_leg{};            ///< spin-free leg angular velocities s_i x s_i_dot [rad/s]
  Mat6 J = Mat6::Zero();             ///< task-space mass matrix [kg, kg m, kg m^2]
  Vec6 eta = Vec6::Zero();           ///< task-space bias: Coriolis, gravity, friction [N, N m]
  Vec6 Hdot_T_twist = Vec6::Zero();  ///< (dH/dt)^T twist [m/s^2]
  Mat6 A = Mat6::Zero();             ///< joint-space mass matrix H^-1 J H^-T [kg] (kAll)
  Vec6 B = Vec6::Zero();             ///< joint-space bias [N] (kAll)
  Eigen::PartialPivLU<Mat6> H_lu;    ///< factorisation of H (for H^-1 products; kAll)
  Eigen::LLT<Mat6> J_llt;            ///< Cholesky factor of J (SPD; forward dynamics)
};

/// Evaluates kinematics, J, eta and, with kAll, A and B at (pose, twist). No allocation.
void computeDynamics(const Model& model, const Vec6& pose, const Vec6& twist, DynamicsData& d,
                     DynamicsParts parts = DynamicsParts::kAll);

/// The same terms after inverseKinematics(model, pose, d.kin) was already run (by the caller or
/// forward kinematics) at `pose`: J, eta, (dH/dt)^T twist and Ldot, nothing factorised. No
/// allocation.
void computeTaskSpaceTerms(const Model& model, const Vec6& twist, DynamicsData& d);

/// Leg velocities Ldot = H^T twist [m/s] and (dH/dt)^T twist [m/s^2] at the kinematics `kin`
/// (no dynamics: what a reference needs in leg space).
void legRates(const KinematicsData& kin, const Vec6& twist, Vec6& Ldot, Vec6& Hdot_T_twist);

/// Twist derivative [m/s^2, rad/s^2] from leg forces f [N] and an external wrench on the platform
/// (force [N] and moment about the platform origin [N m], base frame), after computeDynamics().
Vec6 forwardDynamics(const DynamicsData& d, const Vec6& f, const Vec6& w_ext = Vec6::Zero());

/// Leg forces [N] that produce the twist derivative `twist_dot`, after computeDynamics(kAll).
Vec6 inverseDynamics(const DynamicsData& d, const Vec6& twist_dot,
                     const Vec6& w_ext = Vec6::Zero());

/// Leg accelerations [m/s^2] from leg forces [N]: A^-1 (f - B) = H^T J^-1 (H f - eta) +
/// (dH/dt)^T twist (joint space), after computeDynamics() with either parts.
Vec6 jointAccelerations(const DynamicsData& d, const Vec6& f);

/// 1/2 twist^T J twist [J], after computeDynamics().
double kineticEnergy(const DynamicsData& d);

/// Gravitational potential energy of platform and legs [J], z = 0 at the base frame origin.
double gravitationalEnergy(const Model& model, const KinematicsData& kin, const Vec6& pose);

/// Power dissipated by viscous friction [W] at the evaluated state.
double frictionPower(const Model& model, const DynamicsData& d);

/// Leg forces [N] that hold `pose` at rest (H f = gravity wrench). Fills `d` at zero twist.
Vec6 staticForces(const Model& model, const Vec6& pose, DynamicsData& d);

}  // namespace stewart::model
