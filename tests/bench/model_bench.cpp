// Google Benchmark figures of the model: IK, FK from a warm start, one full dynamics evaluation,
// and FK plus dynamics as one control tick needs them (goal: under 5 us, docs/benchmarks.md).
#include <benchmark/benchmark.h>

#include "stewart/config/config.hpp"
#include "stewart/model/dynamics.hpp"

namespace {

using namespace stewart::model;

const Model& paperModel() {
  static const Model m(
      stewart::config::loadParameters(std::string(STEWART_CONFIG_DIR) + "/paper.toml").params);
  return m;
}

Vec6 testPose() {
  Vec6 x = paperModel().params().home;
  x.head<3>() += Vec3(0.01, -0.02, 0.015);
  x.tail<3>() += Vec3(0.03, -0.02, 0.05);
  return x;
}

void BM_InverseKinematics(benchmark::State& state) {
  KinematicsData kin;
  const Vec6 x = testPose();
  for (auto _ : state) {
    inverseKinematics(paperModel(), x, kin);
    benchmark::DoNotOptimize(kin.H);
  }
}
BENCHMARK(BM_InverseKinematics);

// Warm start one control period away: the pose moved by 0.2 mm and 1 mrad since the last tick.
void BM_ForwardKinematicsWarmStart(benchmark::State& state) {
  KinematicsData kin;
  const Vec6 x = testPose();
  inverseKinematics(paperModel(), x, kin);
  const Vec6 L = kin.L;
  const Vec6 guess = x + (Vec6() << 2e-4, -2e-4, 2e-4, 1e-3, -1e-3, 1e-3).finished();
  int iterations = 0;
  for (auto _ : state) {
    const FkResult r = forwardKinematics(paperModel(), L, guess, FkOptions{}, kin);
    iterations = r.iterations;
    benchmark::DoNotOptimize(r.pose);
  }
  state.counters["newton_iterations"] = iterations;
}
BENCHMARK(BM_ForwardKinematicsWarmStart);

void BM_Dynamics(benchmark::State& state) {
  DynamicsData d;
  const Vec6 x = testPose();
  const Vec6 v = (Vec6() << 0.1, -0.05, 0.08, 0.2, -0.1, 0.3).finished();
  for (auto _ : state) {
    computeDynamics(paperModel(), x, v, d);
    benchmark::DoNotOptimize(d.A);
    benchmark::DoNotOptimize(d.B);
  }
}
BENCHMARK(BM_Dynamics);

// What the plant's free motion needs per RK4 stage: J, eta and J's factorisation (no A, B).
void BM_DynamicsTaskSpace(benchmark::State& state) {
  DynamicsData d;
  const Vec6 x = testPose();
  const Vec6 v = (Vec6() << 0.1, -0.05, 0.08, 0.2, -0.1, 0.3).finished();
  for (auto _ : state) {
    computeDynamics(paperModel(), x, v, d, DynamicsParts::kTaskSpace);
    benchmark::DoNotOptimize(d.J_llt);
  }
}
BENCHMARK(BM_DynamicsTaskSpace);

// The controller tick's one dynamics evaluation: J, eta and (dH/dt)^T twist on kinematics FK
// already computed (docs/control.md "One tick"): no IK, no factorisation.
void BM_TaskSpaceTerms(benchmark::State& state) {
  DynamicsData d;
  inverseKinematics(paperModel(), testPose(), d.kin);
  const Vec6 v = (Vec6() << 0.1, -0.05, 0.08, 0.2, -0.1, 0.3).finished();
  for (auto _ : state) {
    computeTaskSpaceTerms(paperModel(), v, d);
    benchmark::DoNotOptimize(d.J);
    benchmark::DoNotOptimize(d.eta);
  }
}
BENCHMARK(BM_TaskSpaceTerms);

void BM_ForwardKinematicsPlusDynamics(benchmark::State& state) {
  DynamicsData d;
  KinematicsData kin;
  const Vec6 x = testPose();
  inverseKinematics(paperModel(), x, kin);
  const Vec6 L = kin.L;
  const Vec6 guess = x + (Vec6() << 2e-4, -2e-4, 2e-4, 1e-3, -1e-3, 1e-3).finished();
  const Vec6 v = (Vec6() << 0.1, -0.05, 0.08, 0.2, -0.1, 0.3).finished();
  for (auto _ : state) {
    const FkResult r = forwardKinematics(paperModel(), L, guess, FkOptions{}, kin);
    computeDynamics(paperModel(), r.pose, v, d);
    benchmark::DoNotOptimize(d.A);
  }
}
BENCHMARK(BM_ForwardKinematicsPlusDynamics);

void BM_ForwardDynamicsSolve(benchmark::State& state) {
  DynamicsData d;
  computeDynamics(paperModel(), testPose(), Vec6::Zero(), d);
  const Vec6 f = Vec6::Constant(100.0);
  for (auto _ : state) benchmark::DoNotOptimize(forwardDynamics(d, f));
}
BENCHMARK(BM_ForwardDynamicsSolve);

// What dominates FK: one 6x6 LU per Newton iterate, and the condition estimate at the end.
void BM_Lu6(benchmark::State& state) {
  KinematicsData kin;
  inverseKinematics(paperModel(), testPose(), kin);
  Eigen::PartialPivLU<Mat6> lu;
  for (auto _ : state) {
    lu.compute(kin.H.transpose());
    benchmark::DoNotOptimize(lu);
  }
}
BENCHMARK(BM_Lu6);
void BM_Lu6Rcond(benchmark::State& state) {
  KinematicsData kin;
  inverseKinematics(paperModel(), testPose(), kin);
  Eigen::PartialPivLU<Mat6> lu;
  for (auto _ : state) {
    lu.compute(kin.H.transpose());
    benchmark::DoNotOptimize(lu.rcond());
  }
}
BENCHMARK(BM_Lu6Rcond);

}  // namespace

BENCHMARK_MAIN();
