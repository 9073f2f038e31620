// Unit tests of firmware/core: gains from the paper's design values, the Riccati solver, the
// observer's poles, trajectories and their refusal, the controller's fault reporting, a held
// force, and one controller step allocating nothing.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <vector>

#include "stewart/control/ctc.hpp"
#include "stewart/control/riccati.hpp"
#include "test_util.hpp"

namespace stewart::test {
namespace {

using namespace stewart::control;

// One dynamic-size instantiation of the eigensolver serves every size here: a fixed-size one per
// size cost a minute of compile time each.
Eigen::VectorXcd eigenvalues(const Eigen::MatrixXd& M) {
  return Eigen::EigenSolver<Eigen::MatrixXd>(M).eigenvalues();
}

TEST(Gains, PdFromTheDesignValues) {
  const auto g = pdGains(35.0, 1.0);
  EXPECT_DOUBLE_EQ(g.kp, 1225.0);
  EXPECT_DOUBLE_EQ(g.kd, 70.0);
  EXPECT_DOUBLE_EQ(pdGains(35.0, 0.5).kd, 35.0);  // the seed's printed K_D: zeta = 0.5
}

TEST(Gains, LqrFromTheDesignValues) {
  const auto g = lqrGains(160000.0, 253.0, 0.1);
  ASSERT_TRUE(g);
  EXPECT_NEAR(g->kp, 1264.91, 0.005);
  EXPECT_NEAR(g->kd, 71.13, 0.005);
  // Closed form for the double integrator: K = [sqrt(q1/r), sqrt((q2 + 2 sqrt(q1 r)) / r)].
  EXPECT_NEAR(g->kp, std::sqrt(160000.0 / 0.1), 1e-9);
  EXPECT_NEAR(g->kd, std::sqrt((253.0 + 2 * std::sqrt(160000.0 * 0.1)) / 0.1), 1e-9);
  EXPECT_NEAR(g->omega(), 35.57, 0.01);
  EXPECT_NEAR(g->zeta(), 1.0, 0.001);
  EXPECT_FALSE(lqrGains(0.0, 253.0, 0.1));
}

TEST(Riccati, RefusesAnUnstabilizableSystem) {
  Eigen::Matrix2d A;
  A << 1, 0, 0, 2;  // the second unstable mode cannot be reached by B
  const Eigen::Vector2d B(1, 0);
  const auto P =
      solveCare<2, 1>(A, B, Eigen::Matrix2d::Identity(), Eigen::Matrix<double, 1, 1>::Identity());
  EXPECT_FALSE(P);
}

TEST(Riccati, SolutionIsStabilizingOnRandomSystems) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  int solved = 0;
  for (int k = 0; k < 50; ++k) {
    Eigen::Matrix4d A;
    Eigen::Matrix<double, 4, 2> B;
    for (int i = 0; i < 16; ++i) A(i) = n(rng);
    for (int i = 0; i < 8; ++i) B(i) = n(rng);
    const auto P = solveCare<4, 2>(A, B, Eigen::Matrix4d::Identity(), Eigen::Matrix2d::Identity());
    ASSERT_TRUE(P);  // random (A, B) is controllable with probability 1
    ++solved;
    const Eigen::Matrix4d Acl = A - B * B.transpose() * *P;
    EXPECT_LT(eigenvalues(Acl).real().maxCoeff(), 0.0);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Eigen::MatrixXd(*P))
                  .eigenvalues()
                  .minCoeff(),
              0.0);
  }
  EXPECT_EQ(solved, 50);
}

TEST(Observer, PredictingOverManyPeriodsAtOnceIsThatManyPredictions) {
  // The coast's closed form: predictOver(a, m) is m predict(a) calls (to rounding), and for one
  // period the same arithmetic as predict(a), bit for bit.
  const double T = 0.002;
  LegObserver one(observerGains(200.0, T), T);
  one.reset(Vec6::LinSpaced(0.4, 0.7));
  one.correct(Vec6::LinSpaced(0.4001, 0.7002));  // a velocity to carry
  const Vec6 a = Vec6::LinSpaced(-1.0, 2.0);
  for (int m : {1, 2, 7, 1000}) {
    LegObserver stepped = one, closed = one;
    for (int k = 0; k < m; ++k) stepped.predict(a);
    closed.predictOver(a, m);
    if (m == 1) {
      EXPECT_EQ(closed.length(), stepped.length());
      EXPECT_EQ(closed.velocity(), stepped.velocity());
    }
    EXPECT_LT((closed.length() - stepped.length()).cwiseAbs().maxCoeff(), 1e-12 * m) << m;
    EXPECT_LT((closed.velocity() - stepped.velocity()).cwiseAbs().maxCoeff(), 1e-12 * m) << m;
  }
}

TEST(Observer, ErrorPolesAreWhereTheGainsPutThem) {
  const double T = 0.002, w = 200.0;
  const auto g = observerGains(w, T);
  Eigen::Matrix2d F, KC;
  F << 1, T, 0, 1;
  KC << g.k_position, 0, g.k_velocity, 0;
  const Eigen::Matrix2d E = (Eigen::Matrix2d::Identity() - KC) * F;
  const Eigen::VectorXcd ev = eigenvalues(E);
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(std::abs(ev(i)), std::exp(-w * T), 1e-6);
  // A constant-acceleration motion predicted exactly is tracked without lag.
  LegObserver obs(g, T);
  obs.reset(Vec6::Zero());
  const Vec6 a = Vec6::LinSpaced(-1.0, 2.0);
  for (int k = 1; k <= 50; ++k) {
    obs.predict(a);
    const double t = k * T;
    obs.correct(0.5 * a * t * t);
    EXPECT_LT((obs.velocity() - a * t).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Observer, TheDisturbanceStatesPolesAreWhereTheGainsPutThemAndItConvergesAtThatRate) {
  const double T = 0.002, w = 200.0, wd = 40.0;
  const auto g = observerGains(w, T, wd);
  ASSERT_GT(g.k_disturbance, 0.0);
  Eigen::Matrix3d F, KC = Eigen::Matrix3d::Zero();
  F << 1, T, 0.5 * T * T, 0, 1, T, 0, 0, 1;
  KC.col(0) << g.k_position, g.k_velocity, g.k_disturbance;
  // The a-posteriori error evolves with (I - K C) F: eigenvalues p, p and p_d.
  const Eigen::Matrix3d E = (Eigen::Matrix3d::Identity() - KC) * F;
  const Eigen::Vector3d ev = eigenvalues(E).real();
  std::vector<double> got(ev.data(), ev.data() + 3);
  std::sort(got.begin(), got.end());
  // A double pole is sensitive (error ~ sqrt(eps)): 1e-6 on p, 1e-9 on the simple p_d.
  EXPECT_NEAR(got[0], std::exp(-w * T), 1e-6);
  EXPECT_NEAR(got[1], std::exp(-w * T), 1e-6);
  EXPECT_NEAR(got[2], std::exp(-wd * T), 1e-9);
  // A constant unmodelled acceleration d (the model predicts none): the estimate's error decays
  // as p_d^k once the faster poles have died out, so after k cycles it is within
  // C p_d^k, C from the first 50 cycles' worst ratio (a same-run constant, not a picked one),
  // down to round-off: the measurements reach 0.5 |d| t^2 = 3 m, each rounded by eps 3 m, which
  // the gain k3 turns into k3 eps 3 m per cycle (times 100 for the sum over the decay).
  LegObserver obs(g, T);
  obs.reset(Vec6::Zero());
  const Vec6 d = Vec6::LinSpaced(-0.5, 1.5);
  const double pd = std::exp(-wd * T);
  double C = 0;
  for (int k = 1; k <= 1000; ++k) {
    obs.predict(Vec6::Zero());
    const double t = k * T;
    obs.correct(0.5 * d * t * t);
    const double err = (obs.disturbance() - d).cwiseAbs().maxCoeff();
    const double roundoff = 100.0 * g.k_disturbance * 2.2e-16 * 3.0;
    if (k <= 50)
      C = std::max(C, err / std::pow(pd, k));
    else
      EXPECT_LE(err, 1.01 * C * std::pow(pd, k) + roundoff) << "cycle " << k;
  }
  EXPECT_LT((obs.disturbance() - d).cwiseAbs().maxCoeff(), 1e-9);  // converged: 1e-9 m/s^2
  // Without a disturbance state the observer is the two-state one, bit for bit.
  const auto g2 = observerGains(w, T, 0.0), g0 = observerGains(w, T);
  EXPECT_EQ(g2.k_position, g0.k_position);
  EXPECT_EQ(g2.k_velocity, g0.k_velocity);
  EXPECT_EQ(g2.k_disturbance, 0.0);
}

class ControllerTest : public ::testing::Test {
 protected:
  ControllerTest() : params_(paperParameters()), model_(params_) {
    cfg_.gains = pdGains(35, 1);
    inverseKinematics(model_, params_.home, home_);
    DynamicsData d;
    f_hold_ = staticForces(model_, params_.home, d);
  }
  /// A controller with cfg_, started at rest at home holding the statics.
  CtcController started() const {
    CtcController c(model_, cfg_);
    c.start(home_.L, params_.home, f_hold_);
    return c;
  }
  Parameters params_;
  Model model_;
  CtcConfig cfg_;
  KinematicsData home_;
  Vec6 f_hold_;
};

TEST_F(ControllerTest, CircleStartsAtRestAtItsStartPose) {
  const CircleTrajectory c(params_.home, 0.01, 2.0, 1.0);
  const Reference r0 = c.at(0.0);
  EXPECT_LT((r0.pose - params_.home).norm(), 1e-15);
  EXPECT_LT(r0.twist.norm(), 1e-15);
  EXPECT_LT(r0.twist_dot.norm(), 1e-15);
  // After the ramp: |v| = r Omega and |a| = r Omega^2.
  const Reference r = c.at(1.7);
  EXPECT_NEAR(r.twist.head<3>().norm(), 0.01 * M_PI, 1e-12);
  EXPECT_NEAR(r.twist_dot.head<3>().norm(), 0.01 * M_PI * M_PI, 1e-12);
  // Continuity of the phase at the end of the ramp.
  EXPECT_LT((c.at(1.0 - 1e-9).pose - c.at(1.0 + 1e-9).pose).norm(), 1e-9);
}

TEST_F(ControllerTest, FileTrajectoryInterpolatesAndRefusesBadFiles) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("stewart-traj-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  {
    std::ofstream f(dir / "ok.csv");
    f << "t,x,y,z,alpha,beta,gamma\n0,0,0,0.395,0,0,0\n1,0.01,0,0.395,0,0,0\n2,0.01,0.01,0.4,0,0,0."
         "02\n";
  }
  const FileTrajectory ok((dir / "ok.csv").string());
  EXPECT_DOUBLE_EQ(ok.duration(), 2.0);
  EXPECT_NEAR(ok.at(1.0).pose(0), 0.01, 1e-15);  // passes through the samples
  EXPECT_NEAR(ok.at(2.0).pose(5), 0.02, 1e-15);
  EXPECT_LT(ok.at(0.0).twist.norm(), 1e-15);  // starts and ends at rest
  EXPECT_LT(ok.at(2.0).twist.norm(), 1e-15);
  EXPECT_NEAR(ok.at(5.0).pose(2), 0.4, 1e-15);  // holds the last sample afterwards
  // Velocity is the derivative of the interpolated pose.
  const double h = 1e-6;
  EXPECT_NEAR(ok.at(0.7).twist(0), (ok.at(0.7 + h).pose(0) - ok.at(0.7 - h).pose(0)) / (2 * h),
              1e-8);
  {
    std::ofstream f(dir / "bad.csv");
    f << "0,0,0,0.395,0,0,0\n0,0,0,0.4\n";
  }
  // A refused file: the message names the file, the line and the reason.
  const auto refused = [&dir](const char* name, const std::string& why) {
    try {
      const FileTrajectory bad((dir / name).string());
      ADD_FAILURE() << "accepted " << name;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(name + std::string(":2: ") + why), std::string::npos)
          << e.what();
    }
  };
  refused("bad.csv", "expected 7 numbers");
  EXPECT_THROW(FileTrajectory((dir / "missing.csv").string()), std::runtime_error);
  {
    std::ofstream f(dir / "nan.csv");
    f << "0,0,0,0.395,0,0,0\n1,0,nan,0.395,0,0,0\n";
  }
  refused("nan.csv", "not a finite number");
  // Where a time comes from: the header is line 1, the samples lines 2-4.
  EXPECT_EQ(ok.where(1.0), "line 3");
  EXPECT_EQ(ok.where(0.5), "lines 2-3");
  EXPECT_EQ(ok.where(9.0), "line 4");
  std::filesystem::remove_all(dir);
}

TEST_F(ControllerTest, InfeasibleTrajectoriesAreRefusedWithTheReason) {
  TrajectoryLimits lim{Vec6::Constant(0.36), Vec6::Constant(0.84), 200.0, 1500.0};
  EXPECT_EQ(
      checkTrajectory(model_, CircleTrajectory(params_.home, 0.01, 2.0, 1.0), 4.0, 0.002, lim), "");
  const std::string big =
      checkTrajectory(model_, CircleTrajectory(params_.home, 0.02, 2.0, 1.0), 4.0, 0.002, lim);
  EXPECT_NE(big.find("above the maximum force 1500 N"), std::string::npos) << big;
  Vec6 far = Vec6::Zero();
  far(2) = 0.3;
  const std::string stroke =
      checkTrajectory(model_, StepTrajectory(params_.home, far, 0.0, 20.0), 20.0, 0.01, lim);
  EXPECT_NE(stroke.find("outside its stroke"), std::string::npos) << stroke;
  lim.max_cond_H = 50.0;
  const std::string cond = checkTrajectory(model_, HoldTrajectory(params_.home), 0.1, 0.002, lim);
  EXPECT_NE(cond.find("cond(H)"), std::string::npos) << cond;
  lim.max_cond_H = 200.0;
  lim.max_speed_m_per_s = 0.001;  // the 10 mm circle moves its legs at up to ~30 mm/s
  const std::string fast =
      checkTrajectory(model_, CircleTrajectory(params_.home, 0.01, 2.0, 1.0), 4.0, 0.002, lim);
  EXPECT_NE(fast.find("m/s, above the actuator's 0.001 m/s"), std::string::npos) << fast;
}

TEST_F(ControllerTest, AnFkFailureIsReportedNotReplacedByTheLastPose) {
  CtcController c = started();
  const KinematicsData& kin = home_;
  const HoldTrajectory hold(params_.home);
  EXPECT_EQ(c.step(kin.L, 0.0, hold).status, CtcStatus::kOk);
  const CtcOutput bad = c.step(Vec6::Constant(0.05), 0.002, hold);  // unreachable lengths
  EXPECT_EQ(bad.status, CtcStatus::kFkFailed);
  EXPECT_EQ(bad.force_N, Vec6::Zero());
}

TEST_F(ControllerTest, CommandsRespectTheForceAndRateLimits) {
  cfg_.max_force_N = 1200.0;
  cfg_.max_force_rate_N_per_s = 1e4;  // 20 N per 2 ms cycle
  CtcController c = started();
  const KinematicsData& kin = home_;
  const Vec6 f0 = f_hold_;
  Vec6 delta = Vec6::Zero();
  delta(2) = 0.01;  // a 1 cm step: a large demand
  const StepTrajectory step(params_.home, delta, 0.0, 0.0);
  Vec6 prev = f0;
  for (int k = 0; k < 20; ++k) {
    const CtcOutput out = c.step(kin.L, k * 0.002, step);
    ASSERT_EQ(out.status, CtcStatus::kOk);
    EXPECT_LE(out.force_N.cwiseAbs().maxCoeff(), 1200.0);
    EXPECT_LE((out.force_N - prev).cwiseAbs().maxCoeff(), 20.0 + 1e-9);
    EXPECT_TRUE(out.saturated);
    prev = out.force_N;
  }
}

TEST_F(ControllerTest, AHeldForceIsTheCommandInFlightAndItsPredictionKnowsIt) {
  // Two controllers fed the same lengths (pinned at home under a 1 mm step: the law pushes);
  // the second holds its force at step 3. Held, it returns the command in flight, unflagged.
  // One step later both are corrected with the same lengths from the same a-priori estimate,
  // so their predictions for the SYNC after differ only by the held force's effect over one
  // period: T^2/2 A^-1 (f_held - f_law), A^-1 = H^T J^-1 H at the law's state (home here, to
  // within the um of motion the law predicts: a relative difference of order 1e-4).
  CtcController a = started(), b = started();
  Vec6 delta = Vec6::Zero();
  delta(2) = 0.001;
  const StepTrajectory step(params_.home, delta, 0.0, 0.0);
  const double T = cfg_.period_s;
  Vec6 f_prev = Vec6::Zero(), f_law = Vec6::Zero(), f_held = Vec6::Zero();
  for (int k = 0; k < 5; ++k) {
    b.holdForce(k == 3);
    const CtcOutput oa = a.step(home_.L, k * T, step), ob = b.step(home_.L, k * T, step);
    ASSERT_EQ(oa.status, CtcStatus::kOk);
    ASSERT_EQ(ob.status, CtcStatus::kOk);
    EXPECT_FALSE(ob.saturated) << k;
    if (k < 3) {
      EXPECT_EQ(ob.force_N, oa.force_N) << k;
    }
    if (k == 3) {
      EXPECT_EQ(ob.force_N, f_prev) << "held: the command in flight";
      EXPECT_GT((oa.force_N - f_prev).cwiseAbs().maxCoeff(), 1.0) << "the law would change it";
      f_law = oa.force_N;
      f_held = ob.force_N;
    }
    if (k == 4) {
      DynamicsData d;
      staticForces(model_, params_.home, d);
      const Vec6 dL = 0.5 * T * T * (jointAccelerations(d, f_held) - jointAccelerations(d, f_law));
      const Vec6 got = ob.L_pred_m - oa.L_pred_m;
      EXPECT_GT(dL.cwiseAbs().maxCoeff(), 1e-8);
      EXPECT_LT((got - dL).cwiseAbs().maxCoeff(), 1e-3 * dL.cwiseAbs().maxCoeff())
          << got.transpose();
    }
    f_prev = oa.force_N;
  }
}

TEST_F(ControllerTest, ACoastCarriesTheLastPredictionOnAtItsAccelerations) {
  // On the circle, fed its own predictions as measurements (a plant that does what the model
  // says). After a step, coast(m) is the a-priori estimate carried m more periods at the
  // period's accelerations: c(m) = L1 + m T V1 + (m T)^2 / 2 a, quadratic in m with second
  // difference T^2 a, the same for every m (here a != 0: the circle accelerates); c(0) is the
  // step's prediction. The step after a coast, fed the coasted lengths at the late SYNC, runs.
  CtcController c = started();
  const CircleTrajectory circle(params_.home, 0.01, 2.0, 1.0);
  const double T = cfg_.period_s;
  Vec6 L = home_.L;
  CtcOutput out;
  for (int k = 0; k < 400; ++k) {  // into the circle's ramp: moving and accelerating
    out = c.step(L, k * T, circle);
    ASSERT_EQ(out.status, CtcStatus::kOk) << k;
    L = out.L_pred_m;
  }
  std::array<Vec6, 4> cm;
  cm[0] = out.L_pred_m;
  for (int m = 1; m < 4; ++m) {
    CtcController copy = c;
    cm[static_cast<std::size_t>(m)] = copy.coast(m);
  }
  EXPECT_EQ(CtcController(c).coast(0), cm[0]);
  const Vec6 d2 = cm[2] - 2.0 * cm[1] + cm[0], d3 = cm[3] - 2.0 * cm[2] + cm[1];
  EXPECT_GT(d2.cwiseAbs().maxCoeff(), 1e-12) << "the circle accelerates";
  EXPECT_LT((d3 - d2).cwiseAbs().maxCoeff(), 1e-15) << d2.transpose() << "\n" << d3.transpose();
  EXPECT_GT((cm[3] - cm[0]).cwiseAbs().maxCoeff(), 1e-7) << "the legs move on";
  CtcController late = c;
  const Vec6 L_late = late.coast(3);
  EXPECT_EQ(late.step(L_late, (400 + 3) * T, circle).status, CtcStatus::kOk);
}

TEST_F(ControllerTest, OneControllerStepAllocatesNothing) {
  CtcController c = started();
  const KinematicsData& kin = home_;
  const CircleTrajectory circle(params_.home, 0.01, 2.0, 1.0);
  Eigen::internal::set_is_malloc_allowed(false);
  const CtcOutput out = c.step(kin.L, 0.0, circle);
  const CtcOutput out2 = c.step(kin.L, 0.002, circle);
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(out.status, CtcStatus::kOk);
  EXPECT_EQ(out2.status, CtcStatus::kOk);
}

}  // namespace
}  // namespace stewart::test
