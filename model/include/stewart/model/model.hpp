// The constant model of the platform (parameters plus derived constants) and the kinematics:
// inverse kinematics (seed eq. 1), the Jacobian H, forward kinematics by Newton-Raphson.
#pragma once

#include "stewart/model/parameters.hpp"
#include "stewart/model/types.hpp"

namespace stewart::model {

/// R = Rx(alpha) Ry(beta) Rz(gamma) for theta = (alpha, beta, gamma) [rad].
Mat3 rotation(const Vec3& theta);

/// E(theta) with omega = E(theta) * theta_dot (base-frame angular velocity of the XYZ angles).
Mat3 angularVelocityMap(const Vec3& theta);

/// theta_dot = E(theta)^-1 omega in closed form (det E = cos beta; the XYZ angles' singularity
/// at beta = +-90 deg is far outside the workspace).
Vec3 angleRates(const Vec3& theta, const Vec3& omega);
/// The same from E(theta) itself (its entries hold the sines and cosines: no trigonometry).
Vec3 angleRates(const Mat3& E, const Vec3& omega);

/// Immutable model: constructed once from checked parameters; algorithms take it by const ref.
class Model {
 public:
  /// Throws std::invalid_argument if checkParameters() reports an error.
  explicit Model(const Parameters& params);
  const Parameters& params() const { return p_; }
  Vec3 gravity() const { return Vec3(0.0, 0.0, -p_.g); }  ///< [m/s^2], base frame

 private:
  Parameters p_;
};

/// Per-pose kinematic quantities, filled by inverseKinematics(). Preallocated by the caller.
struct KinematicsData {
  Mat3 R = Mat3::Identity();  ///< platform orientation
  Mat3 E = Mat3::Identity();  ///< angularVelocityMap() of the pose's angles
  LegVectors Ra{};            ///< R a_i [m], base frame
  LegVectors l{};             ///< leg vectors B_i -> A_i [m]
  LegVectors s{};             ///< unit leg directions
  Vec6 L = Vec6::Zero();      ///< leg lengths [m]
  Mat6 H = Mat6::Zero();      ///< column i = [s_i; (R a_i) x s_i]; Ldot = H^T twist
};

/// Leg vectors, lengths and H at `pose` (seed eq. 1 with the closure l_i = p + R a_i - b_i).
void inverseKinematics(const Model& model, const Vec6& pose, KinematicsData& kin);

/// The leg lengths alone at `pose` [m] (inverseKinematics' L, without H).
Vec6 legLengths(const Model& model, const Vec6& pose);

struct FkOptions {
  int max_iterations = 30;
  double tolerance_m = 1e-12;  ///< stop when max |L(x) - L*| is below this [m]
  double min_rcond = 1e-7;     ///< reciprocal condition of dL/dx below this = near-singular
};

enum class FkStatus { kConverged, kMaxIterations, kSingular, kNonFinite };
const char* toString(FkStatus status);

struct FkResult {
  FkStatus status = FkStatus::kNonFinite;
  int iterations = 0;
  double residual_m = 0;  ///< max |L(x) - L*| at the last iterate [m]
  double rcond = 0;       ///< reciprocal 1-norm condition of dL/dx where checked (the last iterate;
                          ///< exact when converged, an estimate on a near-singular iterate)
  /// The converged pose; all NaN unless status == kConverged, so it cannot be used by mistake.
  Vec6 pose = Vec6::Constant(std::numeric_limits<double>::quiet_NaN());
  bool converged() const { return status == FkStatus::kConverged; }
};

/// Newton-Raphson on the pose from the warm start `guess`; `kin` holds the last iterate's
/// kinematics on return (valid for the pose when converged), and `jacobian_inverse`, where given
/// and converged, (dL/dx)^-1 with dL/dx = H^T blockdiag(I, E(theta)) at the pose: pose rates
/// from leg rates, and with its transpose H^-1 products, without another factorisation. The
/// converged pose's condition check is exact in the 1-norm (it needs that inverse anyway).
/// `first_step_inverse`, where given, is an approximate (dL/dx)^-1 near `guess` (the last call's
/// `jacobian_inverse` one period of motion back) that takes the first step in place of a
/// factorisation at the guess (a chord step); the iterates after it are Newton steps, and the
/// converged pose's inverse and condition are exact either way. It may alias `jacobian_inverse`.
/// No allocation.
FkResult forwardKinematics(const Model& model, const Vec6& L_target, const Vec6& guess,
                           const FkOptions& options, KinematicsData& kin,
                           Mat6* jacobian_inverse = nullptr,
                           const Mat6* first_step_inverse = nullptr);

/// forwardKinematics from `first`, and where that fails from `fallback` (e.g. the last pose
/// measured, then home: a pose left far away or not finite after a fault). The result of the
/// first start that converges, else the fallback's. No allocation.
FkResult forwardKinematicsWithFallback(const Model& model, const Vec6& L_target, const Vec6& first,
                                       const Vec6& fallback, const FkOptions& options,
                                       KinematicsData& kin);

/// 2-norm condition number of H (singular values; for reports and trajectory checks).
double conditionNumber(const Mat6& H);

}  // namespace stewart::model
