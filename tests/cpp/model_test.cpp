// Unit tests of stewart::model: kinematics, mass matrix, statics, energy and power balance,
// forward/inverse dynamics consistency and freedom from heap allocation.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cstdio>

#include "stewart/model/integrator.hpp"
#include "test_util.hpp"

namespace stewart::test {
namespace {

class ModelTest : public ::testing::Test {
 protected:
  ModelTest() : params_(paperParameters()), model_(params_), sampler_(params_.home) {}
  Parameters params_;
  Model model_;
  PoseSampler sampler_;
};

Parameters frictionless(Parameters p) {
  p.c_p = 0.0;
  p.c_s = 0.0;
  return p;
}

TEST_F(ModelTest, RotationIsXyzProductAndEMapsAngleRatesAndAngleRatesInvertsIt) {
  const Vec3 th(0.3, -0.2, 0.7);
  const Mat3 expected =
      (Eigen::AngleAxisd(th(0), Vec3::UnitX()) * Eigen::AngleAxisd(th(1), Vec3::UnitY()) *
       Eigen::AngleAxisd(th(2), Vec3::UnitZ()))
          .toRotationMatrix();
  EXPECT_LT((rotation(th) - expected).norm(), 1e-15);
  // skew(omega) = Rdot R^T with omega = E theta_dot; Rdot by central differences.
  const Vec3 th_dot(0.4, 1.1, -0.6);
  const double h = 1e-6;
  const Mat3 R_dot = (rotation(th + h * th_dot) - rotation(th - h * th_dot)) / (2 * h);
  const Mat3 W = R_dot * rotation(th).transpose();
  const Vec3 omega(W(2, 1), W(0, 2), W(1, 0));
  EXPECT_LT((omega - angularVelocityMap(th) * th_dot).norm(), 1e-9);
  // angleRates inverts E in closed form.
  EXPECT_LT((angleRates(th, angularVelocityMap(th) * th_dot) - th_dot).norm(), 1e-14);
  EXPECT_LT((angleRates(angularVelocityMap(th), angularVelocityMap(th) * th_dot) - th_dot).norm(),
            1e-14);
}

TEST_F(ModelTest, HomeLegLengthsMatchTheDesign) {
  KinematicsData kin;
  inverseKinematics(model_, params_.home, kin);
  EXPECT_LT((legLengths(model_, params_.home) - kin.L).cwiseAbs().maxCoeff(), 1e-15);
  inverseKinematics(model_, params_.home, kin);
  Vec6 expected;
  expected << 0.6124, 0.4659, 0.4207, 0.7662, 0.5371, 0.4940;  // docs/model.md, 4 decimals
  EXPECT_LT((kin.L - expected).cwiseAbs().maxCoeff(), 0.5e-4);
  const double cond = conditionNumber(kin.H);
  EXPECT_GT(cond, 50.0);  // docs/model.md: cond H = 57.7 at home
  EXPECT_LT(cond, 65.0);
  // The eigenvalue route agrees with the singular values (relative error ~ eps cond^2).
  for (int n = 0; n < 20; ++n) {
    inverseKinematics(model_, sampler_.pose(), kin);
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(
        Eigen::MatrixXd{kin.H});  // dynamic: compiles faster
    const double ref = svd.singularValues()(0) / svd.singularValues()(5);
    EXPECT_NEAR(conditionNumber(kin.H), ref, 1e-9 * ref * ref);
  }
}

TEST_F(ModelTest, ForwardKinematicsInvertsInverseKinematics) {
  KinematicsData kin, kin_fk;
  for (int n = 0; n < 200; ++n) {
    const Vec6 x = sampler_.pose();
    inverseKinematics(model_, x, kin);
    const FkResult r = forwardKinematics(model_, kin.L, params_.home, FkOptions{}, kin_fk);
    ASSERT_TRUE(r.converged()) << toString(r.status) << " at pose " << x.transpose();
    EXPECT_LE(r.iterations, 8);
    EXPECT_LE(r.residual_m, 1e-12);
    EXPECT_LT((r.pose - x).cwiseAbs().maxCoeff(), 1e-10) << "pose " << x.transpose();
    EXPECT_LT((kin_fk.L - kin.L).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST_F(ModelTest, ForwardKinematicsFallsBackToASecondStart) {
  // The fault reset's case: the last pose is NaN (FK failed in the faulted cycle) or far off.
  const Vec6 x = params_.home + (Vec6() << 0.01, -0.01, -0.02, 0.05, 0.03, -0.04).finished();
  KinematicsData kin, kin_fk;
  inverseKinematics(model_, x, kin);
  const Vec6 nan = Vec6::Constant(std::numeric_limits<double>::quiet_NaN());
  FkResult r = forwardKinematicsWithFallback(model_, kin.L, nan, params_.home, FkOptions{}, kin_fk);
  ASSERT_TRUE(r.converged()) << toString(r.status);
  EXPECT_LT((r.pose - x).cwiseAbs().maxCoeff(), 1e-10);
  // A first start from which 8 Newton steps are not enough fails; the fallback then converges.
  FkOptions few;
  few.max_iterations = 8;  // enough from home (ForwardKinematicsInvertsInverseKinematics)
  const Vec6 far = params_.home + (Vec6() << 0.3, -0.3, 0.3, 1.0, -1.0, 1.0).finished();
  ASSERT_FALSE(forwardKinematics(model_, kin.L, far, few, kin_fk).converged());
  r = forwardKinematicsWithFallback(model_, kin.L, far, params_.home, few, kin_fk);
  ASSERT_TRUE(r.converged()) << toString(r.status);
  EXPECT_LT((r.pose - x).cwiseAbs().maxCoeff(), 1e-10);
  // Where the first start converges, its result is taken (the fallback is not tried).
  r = forwardKinematicsWithFallback(model_, kin.L, x, nan, FkOptions{}, kin_fk);
  ASSERT_TRUE(r.converged());
  EXPECT_LE(r.iterations, 1);
}

TEST_F(ModelTest, ForwardKinematicsChordFirstStepIsNewtonsAndFallsBackWhenFarOff) {
  // The controller's case: the first step taken with the inverse of the pose one period (2 ms)
  // back. Its error is D^2 dx with D = I - M dL/dx: the relative change of dL/dx over the
  // period's motion (|dx| / L, L ~ 0.5 m) times the condition of dL/dx. With a guess 0.1 um off
  // (the circle's, a T^2/2 ~ 0.2 um; Newton's own quadratic term |dx|^2 / L ~ 1e-14 m):
  // - the circle's speed (31 mm/s, 63 um per period), D ~ 1e-4 cond: one iterate, as Newton;
  // - drive.max_speed_m_per_s (0.5 m/s per axis, 1 mm per period): D ~ 2e-3 cond, D^2 dx can
  //   exceed 1e-12 m, so it may take one iterate more than Newton, never more than that.
  for (const double speed_m_s : {0.031, 0.5}) {
    int more = 0;
    for (int n = 0; n < 50; ++n) {
      const Vec6 x_last = sampler_.pose();
      const Vec6 x = x_last + 2e-3 * sampler_.twist(speed_m_s, speed_m_s);
      KinematicsData kin, kin_fk;
      inverseKinematics(model_, x_last, kin);
      Mat6 inv_last;
      ASSERT_TRUE(
          forwardKinematics(model_, kin.L, x_last, FkOptions{}, kin_fk, &inv_last).converged());
      inverseKinematics(model_, x, kin);
      const Vec6 guess = x + Vec6::Constant(1e-7);
      Mat6 inv_newton, inv_chord;
      const FkResult newton =
          forwardKinematics(model_, kin.L, guess, FkOptions{}, kin_fk, &inv_newton);
      const FkResult chord =
          forwardKinematics(model_, kin.L, guess, FkOptions{}, kin_fk, &inv_chord, &inv_last);
      ASSERT_TRUE(newton.converged() && chord.converged());
      EXPECT_LE(chord.iterations, newton.iterations + (speed_m_s > 0.1 ? 1 : 0)) << speed_m_s;
      more += chord.iterations - newton.iterations;
      EXPECT_LT((chord.pose - x).cwiseAbs().maxCoeff(), 1e-10);
      // The inverse and the condition are those of the converged pose: a factorisation there.
      EXPECT_LT((inv_chord - inv_newton).cwiseAbs().maxCoeff(), 1e-9 * inv_newton.norm());
      EXPECT_NEAR(chord.rcond, newton.rcond, 1e-9 * newton.rcond);
    }
    std::printf("speed %.3f m/s: %d of 50 took one iterate more than Newton\n", speed_m_s, more);
  }
  // An inverse from far away (here the negated one) makes the residual grow: the solver starts
  // again from the guess with Newton steps and converges to the same pose.
  KinematicsData kin, kin_fk;
  const Vec6 x = params_.home + (Vec6() << 0.01, -0.01, -0.02, 0.05, 0.03, -0.04).finished();
  inverseKinematics(model_, x, kin);
  Mat6 inv;
  ASSERT_TRUE(forwardKinematics(model_, kin.L, x, FkOptions{}, kin_fk, &inv).converged());
  const Mat6 wrong = -inv;
  const FkResult r =
      forwardKinematics(model_, kin.L, params_.home, FkOptions{}, kin_fk, nullptr, &wrong);
  ASSERT_TRUE(r.converged()) << toString(r.status);
  EXPECT_LT((r.pose - x).cwiseAbs().maxCoeff(), 1e-10);
}

TEST_F(ModelTest, ForwardKinematicsNeverReturnsAnUnconvergedPose) {
  KinematicsData kin;
  inverseKinematics(model_, params_.home, kin);
  FkOptions one_step;
  one_step.max_iterations = 1;
  const Vec6 far_guess = params_.home + (Vec6() << 0.05, -0.05, 0.05, 0.2, -0.2, 0.2).finished();
  const FkResult r = forwardKinematics(model_, kin.L, far_guess, one_step, kin);
  EXPECT_EQ(r.status, FkStatus::kMaxIterations);
  EXPECT_FALSE(r.converged());
  EXPECT_TRUE(r.pose.hasNaN());
  EXPECT_GT(r.residual_m, 1e-12);
}

TEST_F(ModelTest, ForwardKinematicsDetectsANearSingularJacobian) {
  // Beta = pi/2 is the singularity of the XYZ angles: dL/dx loses rank there, so the solver
  // must refuse rather than return a pose.
  Vec6 x = params_.home;
  x(4) = M_PI / 2;
  KinematicsData kin;
  inverseKinematics(model_, x, kin);
  const FkResult r = forwardKinematics(model_, kin.L, x, FkOptions{}, kin);
  EXPECT_EQ(r.status, FkStatus::kSingular);
  EXPECT_TRUE(r.pose.hasNaN());
}

TEST_F(ModelTest, JacobianMatchesCentralDifferencesOfInverseKinematics) {
  // Column i of H is [dL_i/dp; dL_i/dphi] with phi a small rotation about the base axes.
  const double h = 1e-6;
  for (int n = 0; n < 20; ++n) {
    const Vec6 x = sampler_.pose();
    KinematicsData kin;
    inverseKinematics(model_, x, kin);
    const Placement c = placement(x);
    auto lengths = [&](const Vec3& dp, const Vec3& dphi) {
      const Mat3 R = Eigen::AngleAxisd(dphi.norm(), dphi.normalized()).toRotationMatrix() * c.R;
      Vec6 L;
      for (int i = 0; i < kLegs; ++i) L(i) = (c.p + dp + R * params_.a[i] - params_.b[i]).norm();
      return L;
    };
    Mat6 H_fd;
    for (int j = 0; j < 6; ++j) {
      Vec3 dp = Vec3::Zero(), dphi = Vec3::Constant(1e-300);
      Vec3 dp2 = dp, dphi2 = dphi;
      if (j < 3) {
        dp(j) = h;
        dp2(j) = -h;
      } else {
        dphi(j - 3) = h;
        dphi2(j - 3) = -h;
      }
      H_fd.row(j) = ((lengths(dp, dphi) - lengths(dp2, dphi2)) / (2 * h)).transpose();
    }
    // Central differences: truncation h^2 |d3L| ~ 1e-12, rounding eps / h ~ 1e-10.
    EXPECT_LT((H_fd - kin.H).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST_F(ModelTest, MassMatrixIsSymmetricPositiveDefiniteAndGivesBodyByBodyKineticEnergy) {
  DynamicsData d;
  for (int n = 0; n < 50; ++n) {
    const Vec6 x = sampler_.pose();
    const Vec6 v = sampler_.twist();
    computeDynamics(model_, x, v, d);
    EXPECT_LT((d.J - d.J.transpose()).cwiseAbs().maxCoeff(), 1e-12 * d.J.norm());
    const Eigen::SelfAdjointEigenSolver<Mat6> es(d.J);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);
    const double T_body = kineticBodyByBody(params_, placement(x), v);
    EXPECT_NEAR(kineticEnergy(d), T_body, 1e-12 * T_body);
    // A = H^-1 J H^-T is symmetric positive definite too, and gives the same energy in L-dot.
    const Eigen::SelfAdjointEigenSolver<Mat6> esA(0.5 * (d.A + d.A.transpose()));
    EXPECT_GT(esA.eigenvalues().minCoeff(), 0.0);
    EXPECT_NEAR(0.5 * d.Ldot.dot(d.A * d.Ldot), T_body, 1e-9 * T_body);
  }
}

TEST_F(ModelTest, StaticForcesMatchVirtualWorkOfThePotential) {
  // H f = dV/dq with V summed body by body and differentiated numerically in the test.
  DynamicsData d;
  const double h = 1e-6;
  for (int n = 0; n < 20; ++n) {
    const Vec6 x = sampler_.pose();
    const Vec6 f = staticForces(model_, x, d);
    const Placement c = placement(x);
    Vec6 grad;
    for (int j = 0; j < 6; ++j) {
      auto V = [&](double e) {
        Placement q = c;
        if (j < 3) {
          q.p(j) += e;
        } else {
          q.R = Eigen::AngleAxisd(e, Vec3::Unit(j - 3)).toRotationMatrix() * c.R;
        }
        return potentialBodyByBody(params_, q);
      };
      grad(j) = (V(h) - V(-h)) / (2 * h);
    }
    // |V| ~ 200 J: rounding error eps |V| / h ~ 4e-8 N; forces are ~1e3 N.
    EXPECT_LT((d.kin.H * f - grad).cwiseAbs().maxCoeff(), 1e-6) << "pose " << x.transpose();
  }
}

TEST_F(ModelTest, HomeHoldingForcesHaveTheExpectedMagnitude) {
  DynamicsData d;
  const Vec6 f = staticForces(model_, params_.home, d);
  // docs/model.md: up to 1172 N with 4 kg legs at this poorly conditioned geometry.
  EXPECT_GT(f.cwiseAbs().maxCoeff(), 800.0);
  EXPECT_LT(f.cwiseAbs().maxCoeff(), 1600.0);
}

TEST_F(ModelTest, ForwardThenInverseDynamicsIsTheIdentity) {
  DynamicsData d;
  for (int n = 0; n < 50; ++n) {
    const Vec6 x = sampler_.pose();
    computeDynamics(model_, x, sampler_.twist(), d);
    const Vec6 f = sampler_.forces(1500.0);
    const Vec6 w_ext = sampler_.forces(20.0);
    const Vec6 acc = forwardDynamics(d, f, w_ext);
    const Vec6 f_back = inverseDynamics(d, acc, w_ext);
    EXPECT_LT((f_back - f).cwiseAbs().maxCoeff(), 1e-8 * 1500.0);
    // Joint space: A Lddot + B = f with Lddot = H^T twist_dot + Hdot^T twist.
    const Vec6 Lddot = d.kin.H.transpose() * acc + d.Hdot_T_twist;
    EXPECT_LT((d.A * Lddot + d.B - (f + d.H_lu.solve(w_ext))).cwiseAbs().maxCoeff(), 1e-7 * 1500.0);
    EXPECT_LT((jointAccelerations(d, f + d.H_lu.solve(w_ext)) - Lddot).cwiseAbs().maxCoeff(),
              1e-8 * Lddot.cwiseAbs().maxCoeff());
  }
}

TEST_F(ModelTest, HdotTransposeTwistMatchesFiniteDifferenceOfLdot) {
  // Ldot = H^T twist; along a motion with constant twist, d/dt Ldot = Hdot^T twist.
  DynamicsData d;
  const double h = 1e-6;
  for (int n = 0; n < 10; ++n) {
    const Vec6 x = sampler_.pose();
    const Vec6 v = sampler_.twist();
    computeDynamics(model_, x, v, d);
    const Vec6 expected = d.Hdot_T_twist;
    auto ldot_at = [&](double t) {
      // pose after time t with a constant twist: p + v t, R = exp(w t) R0.
      const Placement c = placement(x);
      const Vec3 w = v.tail<3>();
      const Mat3 R = Eigen::AngleAxisd(w.norm() * t, w.normalized()).toRotationMatrix() * c.R;
      Vec6 Ld;
      for (int i = 0; i < kLegs; ++i) {
        const Vec3 Ra = R * params_.a[i];
        const Vec3 l = c.p + v.head<3>() * t + Ra - params_.b[i];
        Ld(i) = l.normalized().dot(v.head<3>() + w.cross(Ra));
      }
      return Ld;
    };
    const Vec6 fd = (ldot_at(h) - ldot_at(-h)) / (2 * h);
    EXPECT_LT((fd - expected).cwiseAbs().maxCoeff(), 1e-7);
  }
}

double holdingEnergy(const Model& m, const DynamicsData& d, const Vec6& pose, const Vec6& f) {
  return kineticEnergy(d) + gravitationalEnergy(m, d.kin, pose) - f.dot(d.kin.L);
}

TEST_F(ModelTest, EnergyIsConservedUnderConstantHoldingForces) {
  // Gravity on, frictionless, constant forces (potential m g z - sum f_i L_i): the equilibrium
  // is unstable (docs/model.md), so run 0.2 s from a tiny twist, before the platform leaves.
  const Model m(frictionless(params_));
  DynamicsData d;
  const Vec6 f = staticForces(m, params_.home, d);
  State x{params_.home, (Vec6() << 1e-4, -1e-4, 1e-4, 1e-4, 1e-4, -1e-4).finished()};
  computeDynamics(m, x.pose, x.twist, d);
  const double E0 = holdingEnergy(m, d, x.pose, f);
  const double dt = 1e-4;
  double max_drift = 0.0;
  for (int n = 0; n < 2000; ++n) {
    x = rk4Step(
        m, x, n * dt, dt, [&](double, const DynamicsData&) { return f; }, d);
    computeDynamics(m, x.pose, x.twist, d);
    max_drift = std::max(max_drift, std::abs(holdingEnergy(m, d, x.pose, f) - E0) / std::abs(E0));
  }
  // Still inside the workspace: it moved, but not out of the stroke.
  EXPECT_GT((x.pose - params_.home).norm(), 1e-6);
  EXPECT_GT(d.kin.L.minCoeff(), 0.36);
  EXPECT_LT(d.kin.L.maxCoeff(), 0.84);
  std::printf("max relative energy drift %.3g\n", max_drift);
  EXPECT_LT(max_drift, 1e-8);
}

TEST_F(ModelTest, EnergyIsConservedWithLegSpringsAndNoGravity) {
  // Gravity off, f_i = -k (L_i - L_i0), k = 2e4 N/m, small twist: bounded oscillation for 2 s.
  Parameters p = frictionless(params_);
  p.g = 0.0;
  const Model m(p);
  const double k = 2e4;
  DynamicsData d;
  State x{params_.home, (Vec6() << 0.01, -0.005, 0.008, 0.02, -0.01, 0.015).finished()};
  inverseKinematics(m, x.pose, d.kin);
  const Vec6 L0 = d.kin.L;
  auto energy = [&]() {
    computeDynamics(m, x.pose, x.twist, d);
    return kineticEnergy(d) + 0.5 * k * (d.kin.L - L0).squaredNorm();
  };
  const double E0 = energy();
  const double dt = 1e-4;
  double max_drift = 0.0, max_spring = 0.0;
  for (int n = 0; n < 20000; ++n) {
    x = rk4Step(
        m, x, n * dt, dt,
        [&](double, const DynamicsData& dd) -> Vec6 { return -k * (dd.kin.L - L0); }, d);
    max_drift = std::max(max_drift, std::abs(energy() - E0) / E0);
    max_spring = std::max(max_spring, 0.5 * k * (d.kin.L - L0).squaredNorm());
  }
  EXPECT_GT(max_spring, 0.2 * E0);  // energy really went back and forth into the springs
  std::printf("max relative energy drift %.3g\n", max_drift);
  EXPECT_LT(max_drift, 1e-8);
}

TEST_F(ModelTest, PowerBalanceWithFrictionAndInput) {
  // d/dt (T + V_g) = f . Ldot - friction power, with time-varying forces and friction on.
  DynamicsData d;
  const Vec6 f_hold = staticForces(model_, params_.home, d);
  auto forces = [&](double t, const DynamicsData&) -> Vec6 {
    Vec6 f = f_hold;
    for (int i = 0; i < kLegs; ++i) f(i) += 30.0 * std::sin(40.0 * t + i);
    return f;
  };
  const double h = 1e-5;
  for (int n = 0; n < 10; ++n) {
    State x{sampler_.pose(), sampler_.twist()};
    const double t = 0.01 * n;
    auto energy = [&](const State& s) {
      computeDynamics(model_, s.pose, s.twist, d);
      return kineticEnergy(d) + gravitationalEnergy(model_, d.kin, s.pose);
    };
    const double dE_dt = (energy(rk4Step(model_, x, t, h, forces, d)) -
                          energy(rk4Step(model_, x, t, -h, forces, d))) /
                         (2 * h);
    computeDynamics(model_, x.pose, x.twist, d);
    const double P_in = forces(t, d).dot(d.Ldot);
    const double P_fric = frictionPower(model_, d);
    EXPECT_GT(P_fric, 0.0);
    // Central difference of a smooth E(t): error ~ h^2 E''' plus eps |E| / h ~ 1e-8 W.
    EXPECT_NEAR(dE_dt, P_in - P_fric, 1e-5 * (std::abs(P_in) + P_fric));
  }
}

TEST_F(ModelTest, FrictionDissipatesExactlyItsPower) {
  // With zero input, friction alone: dE/dt = -P_fric (gravity off so the motion is slow).
  Parameters p = params_;
  p.g = 0.0;
  const Model m(p);
  DynamicsData d;
  const double h = 1e-5;
  State x{sampler_.pose(), sampler_.twist()};
  auto zero = [](double, const DynamicsData&) { return Vec6::Zero().eval(); };
  auto T = [&](const State& s) {
    computeDynamics(m, s.pose, s.twist, d);
    return kineticEnergy(d);
  };
  const double dT = (T(rk4Step(m, x, 0, h, zero, d)) - T(rk4Step(m, x, 0, -h, zero, d))) / (2 * h);
  computeDynamics(m, x.pose, x.twist, d);
  EXPECT_NEAR(dT, -frictionPower(m, d), 1e-6 * frictionPower(m, d));
}

TEST_F(ModelTest, TheMallocGuardIsLiveInThisBuild) {
  // Without this, the no-allocation test below could pass vacuously (e.g. under NDEBUG).
  EXPECT_DEATH(
      {
        Eigen::internal::set_is_malloc_allowed(false);
        Eigen::MatrixXd heap(16, 16);
        heap.setZero();
      },
      "heap allocation is forbidden");
}

TEST_F(ModelTest, OneDynamicsEvaluationAllocatesNothing) {
  DynamicsData d;
  KinematicsData kin;
  const Vec6 x = sampler_.pose();
  const Vec6 v = sampler_.twist();
  inverseKinematics(model_, x, kin);
  const Vec6 L = kin.L;
  Eigen::internal::set_is_malloc_allowed(false);
  computeDynamics(model_, x, v, d);
  const Vec6 acc = forwardDynamics(d, Vec6::Constant(100.0));
  const Vec6 f = inverseDynamics(d, acc);
  const FkResult r = forwardKinematics(model_, L, params_.home, FkOptions{}, kin);
  const State next = rk4Step(
      model_, State{x, v}, 0.0, 1e-4, [&](double, const DynamicsData&) { return f; }, d);
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_TRUE(r.converged());
  EXPECT_TRUE(next.pose.allFinite());
}

}  // namespace
}  // namespace stewart::test
