// Newton-Euler dynamics of the platform and the twelve leg parts, reduced to the platform twist.
//
// Leg i (spin-free, as in the seed) is described by the point A_i it shares with the platform:
// l_i = L_i s_i. Its two parts give, with kappa = m_d r_d^2 + I_d + m_u (L - r_u)^2 + I_u,
//   axial (upper part):   F.s = f - c_p Ldot + m_u g.s - m_u (s.l_ddot + r_u |s_dot|^2)
//   moments about B_i:    s x F = (tau_g + tau_f_perp - dH_B/dt) / L
//   dH_B/dt = (kappa / L) s x l_ddot + 2 Ldot (m_u (L - r_u) - kappa / L) s x s_dot
// where F is the force the leg exerts on the platform at A_i, tau_g the moment of the parts'
// weights and tau_f = -c_s omega_i - c_s (omega_i - omega) the joint friction on the leg. So
// F = f s - M_i l_ddot - c_i with M_i = m_u s s^T + kappa / L^2 (I - s s^T), and
// l_ddot = G_i twist_dot + omega x (omega x R a_i), G_i = [I, -[R a_i]x]. The platform's own
// Newton-Euler equations about its origin plus sum G_i^T F_i give J twist_dot + eta = H f.
#include "stewart/model/dynamics.hpp"

#include <Eigen/Cholesky>
#include <cassert>

namespace stewart::model {

namespace {

/// Leg i's velocity terms at the kinematics `k`: Ldot_i [m/s], s_dot_i [1/s] and
/// ((dH/dt)^T twist)_i = d/dt [s; Ra x s] . [v; w] [m/s^2].
struct LegRate {
  double Ldot, Hdot_T_twist;
  Vec3 s_dot;
  Vec3 w_x_Ra;  ///< omega x R a_i [m/s]
};

inline LegRate legRate(const KinematicsData& k, int i, const Vec3& v, const Vec3& w) {
  const Vec3& s = k.s[i];
  const Vec3& Ra = k.Ra[i];
  LegRate r;
  r.w_x_Ra = w.cross(Ra);
  const Vec3 v_A = v + r.w_x_Ra;  // [m/s] velocity of A_i
  r.Ldot = s.dot(v_A);
  r.s_dot = (v_A - r.Ldot * s) * (1.0 / k.L(i));  // one division, not three
  r.Hdot_T_twist = r.s_dot.dot(v) + (r.w_x_Ra.cross(s) + Ra.cross(r.s_dot)).dot(w);
  return r;
}

}  // namespace

void legRates(const KinematicsData& kin, const Vec6& twist, Vec6& Ldot, Vec6& Hdot_T_twist) {
  const Vec3 v = twist.head<3>(), w = twist.tail<3>();
  for (int i = 0; i < kLegs; ++i) {
    const LegRate r = legRate(kin, i, v, w);
    Ldot(i) = r.Ldot;
    Hdot_T_twist(i) = r.Hdot_T_twist;
  }
}

void computeTaskSpaceTerms(const Model& model, const Vec6& twist, DynamicsData& d) {
  const Parameters& p = model.params();
  const Vec3 g_vec = model.gravity();
  const KinematicsData& k = d.kin;
  d.twist = twist;
  const Vec3 v = twist.head<3>();
  const Vec3 w = twist.tail<3>();

  // Platform about its origin O: COG offset r = R r_p, inertia about the COG I_c = R I_p R^T.
  const Vec3 r = k.R * p.r_p;
  const Mat3 I_c = k.R * p.I_p * k.R.transpose();
  const Mat3 r_x = skew(r);
  d.J.topLeftCorner<3, 3>() = p.m_p * Mat3::Identity();
  d.J.topRightCorner<3, 3>() = -p.m_p * r_x;
  d.J.bottomLeftCorner<3, 3>() = p.m_p * r_x;
  d.J.bottomRightCorner<3, 3>() = I_c - p.m_p * r_x * r_x;
  const Vec3 centripetal = w.cross(w.cross(r));
  d.eta.head<3>() = p.m_p * centripetal - p.m_p * g_vec;
  d.eta.tail<3>() = p.m_p * r.cross(centripetal) + w.cross(I_c * w) - p.m_p * r.cross(g_vec);

  // The legs' mass matrices at A_i are M_i = c_i I + beta_i s s^T (c_i = kappa / L^2, beta_i =
  // m_u - c_i), so G_i^T M_i G_i = c_i G_i^T G_i + beta_i h_i h_i^T with h_i = G_i^T s_i the
  // column i of H, and G_i^T G_i = [I, -[Ra]x; [Ra]x, |Ra|^2 I - Ra Ra^T]: summed as scalars,
  // vectors and one 3x3 instead of six 6x6 triple products.
  const double kappa_0 = p.m_d * p.r_d * p.r_d + p.I_d + p.I_u;  // [kg m^2] kappa less m_u's
  double sum_c = 0;
  Vec3 sum_c_Ra = Vec3::Zero();
  Mat3 sum_c_RaRa = Mat3::Zero();
  Vec6 beta;
  for (int i = 0; i < kLegs; ++i) {
    const Vec3& s = k.s[i];
    const Vec3& Ra = k.Ra[i];
    const double L = k.L(i), inv_L = 1.0 / L;  // [m], [1/m]: the loop's only division
    const LegRate lr = legRate(k, i, v, w);
    const double Ldot = lr.Ldot;
    const Vec3& s_dot = lr.s_dot;
    const Vec3 w_leg = s.cross(s_dot);
    d.Ldot(i) = Ldot;
    d.s_dot[i] = s_dot;
    d.omega_leg[i] = w_leg;
    d.Hdot_T_twist(i) = lr.Hdot_T_twist;

    const double upper = L - p.r_u;  // [m] upper COG distance from B_i
    const double kappa = kappa_0 + p.m_u * upper * upper;
    const double c_i = kappa * inv_L * inv_L;
    beta(i) = p.m_u - c_i;

    const Vec3 tau_g = (p.m_d * p.r_d + p.m_u * upper) * s.cross(g_vec);
    const Vec3 tau_f = -p.c_s * w_leg - p.c_s * (w_leg - w);
    const Vec3 moment =
        tau_g + (tau_f - s * s.dot(tau_f)) + 2.0 * Ldot * (kappa * inv_L - p.m_u * upper) * w_leg;
    const Vec3 c = s * (p.c_p * Ldot - p.m_u * g_vec.dot(s) + p.m_u * p.r_u * s_dot.squaredNorm()) -
                   moment.cross(s) * inv_L;
    const Vec3 q = w.cross(lr.w_x_Ra);
    const Vec3 bias = c_i * q + (beta(i) * s.dot(q)) * s + c;  // M_i q + c: leg force bias [N]

    d.eta.head<3>() += bias;
    d.eta.tail<3>() += Ra.cross(bias) - p.c_s * (w_leg - w);  // plus the spherical joint's friction
    sum_c += c_i;
    sum_c_Ra += c_i * Ra;
    sum_c_RaRa += c_i * (Ra.squaredNorm() * Mat3::Identity() - Ra * Ra.transpose());
  }
  const Mat3 sum_x = skew(sum_c_Ra);
  d.J.topLeftCorner<3, 3>().diagonal().array() += sum_c;
  d.J.topRightCorner<3, 3>() -= sum_x;
  d.J.bottomLeftCorner<3, 3>() += sum_x;
  d.J.bottomRightCorner<3, 3>() += sum_c_RaRa;
  // + H diag(beta) H^T: the lower triangle's 21 entries, mirrored (J exactly symmetric).
  for (int col = 0; col < 6; ++col) {
    const Vec6 beta_h = beta.cwiseProduct(k.H.row(col).transpose());  // beta_i H(col, i)
    for (int row = col; row < 6; ++row) d.J(row, col) += k.H.row(row).dot(beta_h);
  }
  d.J.triangularView<Eigen::StrictlyUpper>() = d.J.transpose();
}

void computeDynamics(const Model& model, const Vec6& pose, const Vec6& twist, DynamicsData& d,
                     DynamicsParts parts) {
  inverseKinematics(model, pose, d.kin);
  computeTaskSpaceTerms(model, twist, d);
  d.parts = parts;
  d.J_llt.compute(d.J);
  if (parts == DynamicsParts::kTaskSpace) return;
  d.H_lu.compute(d.kin.H);
  // A = H^-1 J H^-T, B = H^-1 (eta - J H^-T Hdot^T twist): from Ldot = H^T twist.
  const Mat6 JHinvT = d.H_lu.solve(d.J).transpose();  // (H^-1 J)^T = J H^-T (J symmetric)
  d.A.noalias() = d.H_lu.solve(JHinvT);
  d.B.noalias() = d.H_lu.solve(d.eta - JHinvT * d.Hdot_T_twist);
}

Vec6 forwardDynamics(const DynamicsData& d, const Vec6& f, const Vec6& w_ext) {
  return d.J_llt.solve(d.kin.H * f + w_ext - d.eta);
}

Vec6 inverseDynamics(const DynamicsData& d, const Vec6& twist_dot, const Vec6& w_ext) {
  assert(d.parts == DynamicsParts::kAll);
  return d.H_lu.solve(d.J * twist_dot + d.eta - w_ext);
}

Vec6 jointAccelerations(const DynamicsData& d, const Vec6& f) {
  return d.kin.H.transpose() * d.J_llt.solve(d.kin.H * f - d.eta) + d.Hdot_T_twist;
}

double kineticEnergy(const DynamicsData& d) {
  return 0.5 * d.twist.dot(d.J * d.twist);
}

double gravitationalEnergy(const Model& model, const KinematicsData& kin, const Vec6& pose) {
  const Parameters& p = model.params();
  double mz = p.m_p * (pose(2) + (kin.R * p.r_p).z());
  for (int i = 0; i < kLegs; ++i) {
    const double zb = p.b[i].z();
    mz += p.m_d * (zb + p.r_d * kin.s[i].z()) + p.m_u * (zb + (kin.L(i) - p.r_u) * kin.s[i].z());
  }
  return p.g * mz;
}

double frictionPower(const Model& model, const DynamicsData& d) {
  const Parameters& p = model.params();
  const Vec3 w = d.twist.tail<3>();
  double P = p.c_p * d.Ldot.squaredNorm();
  for (int i = 0; i < kLegs; ++i) {
    P += p.c_s * (d.omega_leg[i].squaredNorm() + (d.omega_leg[i] - w).squaredNorm());
  }
  return P;
}

Vec6 staticForces(const Model& model, const Vec6& pose, DynamicsData& d) {
  computeDynamics(model, pose, Vec6::Zero(), d);
  return d.H_lu.solve(d.eta);
}

}  // namespace stewart::model
