// Parameter checks, rotations, inverse and forward kinematics.
#include "stewart/model/model.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <charconv>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace stewart::model {
namespace {

std::string str(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string str(const Mat3& m) {
  std::ostringstream os;
  os.precision(6);
  os << "[[" << m(0, 0) << ", " << m(0, 1) << ", " << m(0, 2) << "], [" << m(1, 0) << ", "
     << m(1, 1) << ", " << m(1, 2) << "], [" << m(2, 0) << ", " << m(2, 1) << ", " << m(2, 2)
     << "]]";
  return os.str();
}

void checkPositive(std::vector<ParameterIssue>& out, const char* key, double v, const char* what) {
  if (!std::isfinite(v) || v <= 0.0) {
    out.push_back({ParameterIssue::Severity::kError, key, str(v),
                   std::string("must be a finite number > 0 (") + what + ")"});
  }
}

void checkNonNegative(std::vector<ParameterIssue>& out, const char* key, double v,
                      const char* what) {
  if (!std::isfinite(v) || v < 0.0) {
    out.push_back({ParameterIssue::Severity::kError, key, str(v),
                   std::string("must be a finite number >= 0 (") + what + ")"});
  }
}

}  // namespace

std::vector<ParameterIssue> checkParameters(const Parameters& p) {
  std::vector<ParameterIssue> out;
  using S = ParameterIssue::Severity;
  for (int i = 0; i < kLegs; ++i) {
    if (!p.a[i].allFinite())
      out.push_back({S::kError, "a", "row " + std::to_string(i + 1), "must be finite"});
    if (!p.b[i].allFinite())
      out.push_back({S::kError, "b", "row " + std::to_string(i + 1), "must be finite"});
  }
  checkPositive(out, "m_p", p.m_p, "platform mass, kg");
  checkPositive(out, "m_d", p.m_d, "lower leg mass, kg");
  checkPositive(out, "m_u", p.m_u, "upper leg mass, kg");
  checkNonNegative(out, "r_d", p.r_d, "lower COG distance from B_i, m");
  checkNonNegative(out, "r_u", p.r_u, "upper COG distance from A_i, m");
  checkNonNegative(out, "I_d", p.I_d, "transverse inertia, kg m^2");
  checkNonNegative(out, "I_u", p.I_u, "transverse inertia, kg m^2");
  checkNonNegative(out, "c_p", p.c_p, "viscous friction, N s/m");
  checkNonNegative(out, "c_s", p.c_s, "viscous friction, N m s/rad");
  checkNonNegative(out, "g", p.g, "gravity, m/s^2");
  if (!p.r_p.allFinite()) out.push_back({S::kError, "r_p", "", "must be finite"});
  if (!p.home.allFinite()) out.push_back({S::kError, "home", "", "must be finite"});
  if (!p.I_p.allFinite()) {
    out.push_back({S::kError, "I_p", str(p.I_p), "must be finite"});
  } else if ((p.I_p - p.I_p.transpose()).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + p.I_p.norm())) {
    out.push_back({S::kError, "I_p", str(p.I_p), "must be symmetric (an inertia tensor)"});
  } else {
    const Eigen::SelfAdjointEigenSolver<Mat3> es(p.I_p, Eigen::EigenvaluesOnly);
    const Vec3 ev = es.eigenvalues();
    if (ev.minCoeff() <= 0.0) {
      out.push_back({S::kError, "I_p", str(p.I_p),
                     "not positive definite (eigenvalues " + str(ev(0)) + ", " + str(ev(1)) + ", " +
                         str(ev(2)) + " kg m^2)"});
    } else if (ev(0) + ev(1) < ev(2) * (1.0 - 1e-12)) {
      // Principal moments of a real body satisfy I1 + I2 >= I3.
      out.push_back({S::kWarning, "I_p", str(p.I_p),
                     "principal moments " + str(ev(0)) + ", " + str(ev(1)) + ", " + str(ev(2)) +
                         " kg m^2 break the triangle inequality I1 + I2 >= I3"});
    }
  }
  return out;
}

Model::Model(const Parameters& params) : p_(params) {
  for (const auto& issue : checkParameters(p_)) {
    if (issue.severity == ParameterIssue::Severity::kError) {
      throw std::invalid_argument("model parameter " + issue.key + " = " + issue.value + ": " +
                                  issue.reason);
    }
  }
}

namespace {

/// R = Rx Ry Rz and E from one set of sines and cosines.
void rotationAndMap(const Vec3& theta, Mat3& R, Mat3& E) {
  const double ca = std::cos(theta(0)), sa = std::sin(theta(0));
  const double cb = std::cos(theta(1)), sb = std::sin(theta(1));
  const double cg = std::cos(theta(2)), sg = std::sin(theta(2));
  // Rx(alpha) Ry(beta) Rz(gamma), multiplied out.
  R << cb * cg, -cb * sg, sb,                                     //
      sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb,  //
      -ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb;
  // omega = alpha_dot e_x + beta_dot Rx e_y + gamma_dot Rx Ry e_z.
  E << 1, 0, sb, 0, ca, -sa * cb, 0, sa, ca * cb;
}

}  // namespace

Mat3 rotation(const Vec3& theta) {
  Mat3 R, E;
  rotationAndMap(theta, R, E);
  return R;
}

Mat3 angularVelocityMap(const Vec3& theta) {
  Mat3 R, E;
  rotationAndMap(theta, R, E);
  return E;
}

Vec3 angleRates(const Vec3& theta, const Vec3& omega) {
  // omega = (alpha_dot + sb gamma_dot, ca beta_dot - sa cb gamma_dot, sa beta_dot + ca cb
  // gamma_dot).
  const double ca = std::cos(theta(0)), sa = std::sin(theta(0));
  const double cb = std::cos(theta(1)), sb = std::sin(theta(1));
  const double beta_dot = ca * omega(1) + sa * omega(2);
  const double gamma_dot = (ca * omega(2) - sa * omega(1)) / cb;
  return Vec3(omega(0) - sb * gamma_dot, beta_dot, gamma_dot);
}

Vec3 angleRates(const Mat3& E, const Vec3& omega) {
  // E = [1 0 sb; 0 ca -sa cb; 0 sa ca cb], so cb = ca (ca cb) - sa (-sa cb).
  const double sb = E(0, 2), ca = E(1, 1), sa = E(2, 1);
  const double cb = ca * E(2, 2) - sa * E(1, 2);
  const double beta_dot = ca * omega(1) + sa * omega(2);
  const double gamma_dot = (ca * omega(2) - sa * omega(1)) / cb;
  return Vec3(omega(0) - sb * gamma_dot, beta_dot, gamma_dot);
}

void inverseKinematics(const Model& model, const Vec6& pose, KinematicsData& kin) {
  const Parameters& p = model.params();
  rotationAndMap(pose.tail<3>(), kin.R, kin.E);
  const Vec3 pos = pose.head<3>();
  for (int i = 0; i < kLegs; ++i) {
    kin.Ra[i] = kin.R * p.a[i];
    kin.l[i] = pos + kin.Ra[i] - p.b[i];
    kin.L(i) = kin.l[i].norm();
    kin.s[i] = kin.l[i] * (1.0 / kin.L(i));  // one division, not three
    kin.H.col(i).head<3>() = kin.s[i];
    kin.H.col(i).tail<3>() = kin.Ra[i].cross(kin.s[i]);
  }
}

Vec6 legLengths(const Model& model, const Vec6& pose) {
  const Parameters& p = model.params();
  const Mat3 R = rotation(pose.tail<3>());
  const Vec3 pos = pose.head<3>();
  Vec6 L;
  for (int i = 0; i < kLegs; ++i) L(i) = (pos + R * p.a[i] - p.b[i]).norm();
  return L;
}

const char* toString(FkStatus status) {
  switch (status) {
    case FkStatus::kConverged: return "converged";
    case FkStatus::kMaxIterations: return "no convergence within the iteration limit";
    case FkStatus::kSingular: return "near-singular Jacobian";
    case FkStatus::kNonFinite: return "non-finite iterate";
  }
  return "unknown";
}

FkResult forwardKinematics(const Model& model, const Vec6& L_target, const Vec6& guess,
                           const FkOptions& options, KinematicsData& kin, Mat6* jacobian_inverse,
                           const Mat6* first_step_inverse) {
  FkResult result;
  const Vec6 target = L_target;  // L_target may alias kin.L, which every iterate overwrites
  Vec6 x = guess;
  Eigen::PartialPivLU<Mat6> lu;
  Mat6 Jx;
  double chord_from_m = -1.0;  // the guess's residual where the first step was a chord step [m]
  for (int it = 0;; ++it) {
    inverseKinematics(model, x, kin);
    Vec6 r = kin.L - target;
    result.iterations = it;
    result.residual_m = r.cwiseAbs().maxCoeff();
    if (it == 1 && chord_from_m >= 0.0 && !(result.residual_m < chord_from_m)) {
      // The given inverse was not near enough to reduce the residual: Newton from the guess.
      x = guess;
      inverseKinematics(model, x, kin);
      r = kin.L - target;
      result.residual_m = r.cwiseAbs().maxCoeff();
    }
    if (!x.allFinite() || !std::isfinite(result.residual_m)) {
      result.status = FkStatus::kNonFinite;
      return result;
    }
    const bool converged = result.residual_m <= options.tolerance_m;
    // dL/dx = H^T blockdiag(I, E(theta)): the pose uses XYZ angles, H^T maps twists.
    Jx.leftCols<3>() = kin.H.topRows<3>().transpose();
    Jx.rightCols<3>().noalias() = kin.H.bottomRows<3>().transpose() * kin.E;
    if (!converged && it == 0 && first_step_inverse != nullptr && options.max_iterations > 0) {
      // No factorisation at the guess: the Newton step dx = (dL/dx)^-1 r by two terms of the
      // Neumann series in D = I - M dL/dx, M the given inverse: dx = M r + M (r - dL/dx M r),
      // whose error is D^2 dx. |D| is the relative change of dL/dx over one period's motion
      // (parts in 1e4 on the circle) times its condition: the step is Newton's to below the FK
      // tolerance there (three products instead of a factorisation); at the drives' top speed
      // it may need one iterate more (model_test). The next iterate is checked as usual.
      const Vec6 dx0 = *first_step_inverse * r;
      x -= dx0 + *first_step_inverse * (r - Jx * dx0);
      chord_from_m = result.residual_m;
      continue;
    }
    lu.compute(Jx);
    if (converged) {
      // The condition at the converged pose, exactly: 1 / (|dL/dx|_1 |(dL/dx)^-1|_1).
      // Column by column: Eigen's matrix right-hand side takes its blocked dynamic-size path.
      Mat6 inv;
      for (int j = 0; j < 6; ++j) inv.col(j) = lu.solve(Vec6::Unit(j));
      result.rcond = 1.0 / (Jx.cwiseAbs().colwise().sum().maxCoeff() *
                            inv.cwiseAbs().colwise().sum().maxCoeff());
      if (!(result.rcond >= options.min_rcond)) {
        result.status = FkStatus::kSingular;
        return result;
      }
      result.status = FkStatus::kConverged;
      result.pose = x;
      if (jacobian_inverse) *jacobian_inverse = inv;
      return result;
    }
    // On an iterate whose pivots already hint at near-singularity, the estimate (about two
    // factorisations) decides whether to go on.
    const auto pivots = lu.matrixLU().diagonal().cwiseAbs();
    if (pivots.minCoeff() < options.min_rcond * pivots.maxCoeff()) {
      result.rcond = lu.rcond();
      if (!(result.rcond >= options.min_rcond)) {
        result.status = FkStatus::kSingular;
        return result;
      }
    }
    if (it >= options.max_iterations) {
      result.status = FkStatus::kMaxIterations;
      return result;
    }
    x -= lu.solve(r);
  }
}

FkResult forwardKinematicsWithFallback(const Model& model, const Vec6& L_target, const Vec6& first,
                                       const Vec6& fallback, const FkOptions& options,
                                       KinematicsData& kin) {
  const Vec6 target = L_target;  // may alias kin.L
  if (first.allFinite()) {
    const FkResult r = forwardKinematics(model, target, first, options, kin);
    if (r.converged()) return r;
  }
  return forwardKinematics(model, target, fallback, options, kin);
}

double conditionNumber(const Mat6& H) {
  // From the eigenvalues of H^T H (the squared singular values), cheaper than a Jacobi SVD: the
  // smallest is accurate to about eps cond^2 relative, 1e-11 at the trajectory check's 200.
  const Eigen::SelfAdjointEigenSolver<Mat6> es(H.transpose() * H, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues()(0), hi = es.eigenvalues()(5);
  return lo > 0.0 ? std::sqrt(hi / lo) : std::numeric_limits<double>::infinity();
}

}  // namespace stewart::model
