// Google Benchmark figures of one controller tick (CtcController::step on the circle) and of one
// plant period: the shipped scheme (rig.toml's substep, each substep's first stage reusing the
// last one's final evaluation, the task-space terms only, the actuator lag in closed form) and,
// for comparison, the scheme before it (20 RK4 substeps of 0.1 ms, full evaluations) for the
// guest CPU budget (docs/benchmarks.md).
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "stewart/config/config.hpp"
#include "stewart/control/ctc.hpp"
#include "stewart/model/integrator.hpp"

namespace {

using namespace stewart;

const model::Model& paperModel() {
  static const model::Model m(
      config::loadParameters(std::string(STEWART_CONFIG_DIR) + "/paper.toml").params);
  return m;
}

void BM_CtcStep(benchmark::State& state) {
  const auto& m = paperModel();
  control::CtcConfig cfg;
  cfg.gains = control::pdGains(35, 1);
  control::CtcController c(m, cfg);
  model::DynamicsData d;
  model::inverseKinematics(m, m.params().home, d.kin);
  const model::Vec6 L = d.kin.L;
  c.start(L, m.params().home, model::staticForces(m, m.params().home, d));
  const control::CircleTrajectory circle(m.params().home, 0.01, 2.0, 1.0);
  double t = 0;
  int iterations = 0;
  for (auto _ : state) {
    const control::CtcOutput out = c.step(L, t, circle);
    iterations = out.fk_iterations;
    benchmark::DoNotOptimize(out);
    t += 1e-9;  // the same state every tick: a steady figure
  }
  state.counters["fk_iterations"] = iterations;
}
BENCHMARK(BM_CtcStep);

// The tick on the moving circle: the lengths of the reference at each SYNC, so FK starts one
// period of motion away and the observer, prediction and law all act (cycles through 4 s).
void BM_CtcStepCircle(benchmark::State& state) {
  const auto& m = paperModel();
  control::CtcConfig cfg;
  cfg.gains = control::pdGains(35, 1);
  cfg.actuator_time_constant_s = 5e-4;  // config/rig.toml's drive.force_time_constant_s
  cfg.disturbance_omega_rad_s = 40.0;   // and its disturbance observer
  control::CtcController c(m, cfg);
  model::DynamicsData d;
  const control::CircleTrajectory circle(m.params().home, 0.01, 2.0, 1.0);
  std::vector<model::Vec6> L;
  for (int k = 0; k < 2000; ++k) {
    model::inverseKinematics(m, circle.at(k * cfg.period_s).pose, d.kin);
    L.push_back(d.kin.L);
  }
  c.start(L[0], m.params().home, model::staticForces(m, m.params().home, d));
  std::size_t k = 0;
  double iterations = 0, ticks = 0;
  for (auto _ : state) {
    const control::CtcOutput out = c.step(L[k], static_cast<double>(k) * cfg.period_s, circle);
    iterations += out.fk_iterations;
    ++ticks;
    benchmark::DoNotOptimize(out);
    if (++k == L.size()) {
      k = 0;
      state.PauseTiming();
      c.start(L[0], m.params().home, model::staticForces(m, m.params().home, d));
      state.ResumeTiming();
    }
  }
  state.counters["fk_iterations"] = iterations / ticks;
}
BENCHMARK(BM_CtcStepCircle);

void BM_PlantPeriod20Rk4(benchmark::State& state) {
  const auto& m = paperModel();
  model::DynamicsData d;
  const model::Vec6 f = model::staticForces(m, m.params().home, d);
  const model::State x0{m.params().home, model::Vec6::Zero()};
  for (auto _ : state) {
    model::State x = x0;
    for (int s = 0; s < 20; ++s) {
      x = model::rk4Step(
          m, x, s * 1e-4, 1e-4, [&](double, const model::DynamicsData&) { return f; }, d);
    }
    benchmark::DoNotOptimize(x.pose);
  }
}
BENCHMARK(BM_PlantPeriod20Rk4);

void BM_PlantPeriod(benchmark::State& state) {
  const auto rig = config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
  const auto& m = paperModel();
  const double T = 1.0 / rig.control.rate_hz, tau = rig.plant.actuator_time_constant_s;
  const int n = static_cast<int>(std::ceil(T / rig.plant.substep_s - 1e-9));
  const double h = T / n;
  model::DynamicsData d;
  const model::Vec6 f_cmd = model::staticForces(m, m.params().home, d);
  const model::Vec6 f_start = f_cmd + model::Vec6::Constant(5.0);  // the lag acting
  const model::State x0{m.params().home, model::Vec6::Zero()};
  const auto parts = model::DynamicsParts::kTaskSpace;
  for (auto _ : state) {
    model::State x = x0;
    model::Vec6 f0 = f_start;
    model::computeDynamics(m, x.pose, x.twist, d, parts);  // once per run of periods in the plant
    for (int s = 0; s < n; ++s) {
      const double t0 = s * h;
      x = model::rk4StepContinuing(
          m, x, t0, h,
          [&](double t, const model::DynamicsData&) {
            return (f_cmd + (f0 - f_cmd) * std::exp(-(t - t0) / tau)).eval();
          },
          [](double) { return model::Vec6::Zero().eval(); }, parts, d);
      f0 = f_cmd + (f0 - f_cmd) * std::exp(-h / tau);
    }
    benchmark::DoNotOptimize(x.pose);
  }
  state.counters["substeps"] = n;
}
BENCHMARK(BM_PlantPeriod);

// The yardstick of the tick's and the plant's goals (docs/benchmarks.md), in the same program
// run as the figures above: one 6x6 LU
// (as model_bench's BM_Lu6). Goals: BM_CtcStepCircle <= 12 x, BM_PlantPeriod <= 100 x this.
void BM_Lu6(benchmark::State& state) {
  model::KinematicsData kin;
  model::Vec6 x = paperModel().params().home;
  x.head<3>() += model::Vec3(0.01, -0.02, 0.015);
  x.tail<3>() += model::Vec3(0.03, -0.02, 0.05);
  model::inverseKinematics(paperModel(), x, kin);
  Eigen::PartialPivLU<model::Mat6> lu;
  for (auto _ : state) {
    lu.compute(kin.H.transpose());
    benchmark::DoNotOptimize(lu);
  }
}
BENCHMARK(BM_Lu6);

}  // namespace

BENCHMARK_MAIN();
