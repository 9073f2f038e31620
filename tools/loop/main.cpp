// stewart-loop: the control law's loop, for analysis against linear theory (docs/control.md). The
// CTC core (nominal model) and the bare dynamics (true model) exchange SYNC, TPDO1 and RPDO1
// through the codec over the in-memory bus, in lockstep, with optional ideal wire; no CANopen
// drive logic and no actuator lag (stewart-sil runs the whole rig). One CSV row per cycle.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/cli/cli.hpp"
#include "stewart/config/config.hpp"
#include "stewart/control/ctc.hpp"
#include "stewart/controller/controller.hpp"
#include "stewart/controller/run_io.hpp"
#include "stewart/model/integrator.hpp"

namespace {

using namespace stewart;
using model::Vec6;

[[noreturn]] void usage(const std::string& m) {
  stewart::cli::fail("stewart-loop", m);
}

struct Options {
  std::string config = config::shippedConfigFile("rig.toml").string(), trajectory = "hold",
              outer_loop, csv;
  double omega_r = -1, xi = -1, duration = 2.0, rate = -1;
  // The trajectory's defaults are stewart-controller's and stewart-sil's (one definition).
  double circle_radius = controller::TrajectoryOptions{}.circle_radius_m,
         circle_period = controller::TrajectoryOptions{}.circle_period_s,
         circle_ramp = controller::TrajectoryOptions{}.circle_ramp_s,
         step_z = controller::TrajectoryOptions{}.step_z_m;
  double force_z = 0.0, force_at = 0.5, payload = 0.0, substep = 1e-4,
         step_at = controller::TrajectoryOptions{}.step_at_s;
  double disturbance_omega = -1;
  bool ideal_encoder = false, ideal_force = false, predict = true;
  std::vector<std::string> set;  ///< --set section.key=value
};

Options parse(int argc, char** argv) {
  using stewart::cli::kFinite;
  using stewart::cli::kPositive;
  Options o;
  CLI::App app{
      "The control law against the bare dynamics in one process (for analysis and "
      "./hil paper); prints a JSON summary, --csv one row per cycle.",
      "stewart-loop"};
  stewart::cli::conventions(
      app,
      "stewart-loop --trajectory circle --outer-loop lqr --duration 4 --csv results/circle.csv");
  stewart::cli::addRunFlags(app, {o.config, o.trajectory, o.outer_loop, o.csv, o.duration, o.rate,
                                  o.circle_radius, o.circle_period, o.set});
  app.add_option("--omega-r", o.omega_r, "PD natural frequency [rad/s] (default: the rig's)")
      ->check(kPositive);
  app.add_option("--xi", o.xi, "PD damping ratio (default: the rig's)")->check(kPositive);
  app.add_option("--circle-ramp", o.circle_ramp, "circle's speed ramp [s]")->check(kFinite);
  app.add_option("--step-z", o.step_z, "step height [m]")->check(kFinite);
  app.add_option("--step-at", o.step_at, "step time [s]")->check(kFinite);
  app.add_option("--force-step-z", o.force_z, "external force along z from --force-step-at [N]")
      ->check(kFinite);
  app.add_option("--force-step-at", o.force_at, "time of the force step [s]")->check(kFinite);
  app.add_option("--payload-kg", o.payload, "added to the plant's (true) platform mass [kg]")
      ->check(kFinite);
  app.add_option("--substep", o.substep, "plant integration step [s]")->check(kPositive);
  app.add_option("--disturbance-omega", o.disturbance_omega,
                 "disturbance observer pole [rad/s], 0 off (default: the rig's)")
      ->check(stewart::cli::kNonNegative);
  bool ideal_wire = false;
  app.add_flag("--ideal-wire", ideal_wire, "no encoder or force quantization");
  app.add_flag("--ideal-encoder", o.ideal_encoder, "no encoder quantization");
  app.add_flag("--ideal-force", o.ideal_force, "no force quantization");
  bool no_predict = false;
  app.add_flag("--no-predict", no_predict, "no one-period prediction");
  stewart::cli::parse(app, argc, argv);
  o.ideal_encoder = o.ideal_encoder || ideal_wire;
  o.ideal_force = o.ideal_force || ideal_wire;
  o.predict = !no_predict;
  if (!(o.duration > 0)) usage("--duration must be > 0");
  return o;
}

int run(const Options& o) {
  config::RigConfig rig = config::loadRigConfig(o.config, config::parseOverrides(o.set));
  if (o.rate > 0) rig.control.rate_hz = o.rate;
  if (!o.outer_loop.empty())
    rig.control.outer_loop =
        o.outer_loop == "pd" ? config::OuterLoop::kPd : config::OuterLoop::kLqr;
  if (o.omega_r > 0) rig.control.pd.omega_r_rad_s = o.omega_r;
  if (o.xi > 0) rig.control.pd.xi = o.xi;
  model::Parameters truth = rig.truth;
  if (o.payload != 0.0) {
    // A payload at the platform COG: more mass, inertia scaled with it.
    truth.I_p *= (truth.m_p + o.payload) / truth.m_p;
    truth.m_p += o.payload;
  }
  const model::Model nominal(rig.nominal), plant(truth);
  const double T = 1.0 / rig.control.rate_hz;
  const int substeps = std::max(1, static_cast<int>(std::lround(T / o.substep)));
  const double h = T / substeps;

  // The law's settings as the controller derives them from the rig file (gains from the design).
  control::CtcConfig cc = controller::settingsFor(rig).ctc;
  cc.predict = o.predict;
  cc.actuator_time_constant_s = 0.0;  // the bare dynamics here have no actuator lag to shape for
  if (o.disturbance_omega >= 0) {
    if (o.disturbance_omega >= cc.observer_omega_rad_s)
      usage("--disturbance-omega must be below the observer's " +
            std::to_string(cc.observer_omega_rad_s) + " rad/s");
    cc.disturbance_omega_rad_s = o.disturbance_omega;
  }

  const Vec6 home = rig.nominal.home;
  std::unique_ptr<control::Trajectory> traj;
  if (o.trajectory == "hold") {
    traj = std::make_unique<control::HoldTrajectory>(home);
  } else if (o.trajectory == "circle") {
    traj = std::make_unique<control::CircleTrajectory>(home, o.circle_radius, o.circle_period,
                                                       o.circle_ramp);
  } else if (o.trajectory == "step") {
    Vec6 delta = Vec6::Zero();
    delta(2) = o.step_z;
    traj = std::make_unique<control::StepTrajectory>(home, delta, o.step_at, 0.0);
  } else {
    traj = std::make_unique<control::FileTrajectory>(o.trajectory);
  }
  control::TrajectoryLimits lim{rig.legs.min_length_m, rig.legs.max_length_m, 200.0, cc.max_force_N,
                                rig.drive.max_speed_m_per_s};
  if (const std::string why = control::checkTrajectory(nominal, *traj, o.duration, T, lim);
      !why.empty()) {
    std::fprintf(stderr, "stewart-loop: error: trajectory refused: %s\n", why.c_str());
    return 2;
  }

  // The bus: the master (controller) and the six drives (plant) on one in-memory bus.
  can::MemoryBus bus;
  can::MemoryEndpoint& master = bus.attach(64);
  can::MemoryEndpoint& drives = bus.attach(64);
  const double res = rig.drive.encoder_resolution_m;
  const double rated = rig.drive.rated_force_N;

  model::DynamicsData d;
  model::State x{home, Vec6::Zero()};
  Vec6 f_hold = model::staticForces(nominal, home, d);
  Vec6 f_applied = f_hold, f_pending = f_hold;  // the drives start holding the nominal statics
  control::CtcController ctc(nominal, cc);
  model::inverseKinematics(plant, x.pose, d.kin);
  ctc.start(d.kin.L, home, f_hold);

  std::FILE* csv = nullptr;
  if (!o.csv.empty()) {
    csv = std::fopen(o.csv.c_str(), "w");
    if (!csv) usage("cannot write --csv " + o.csv);
    std::fprintf(csv, "t");
    for (const char* k : {"L_ref", "L", "e", "Ldot", "Ldot_est", "f_cmd"})
      for (int i = 1; i <= 6; ++i) std::fprintf(csv, ",%s%d", k, i);
    std::fprintf(csv, ",x,y,z,alpha,beta,gamma,fk_iterations\n");
  }
  const long cycles = std::lround(o.duration / T);
  double sum_e2 = 0, max_e = 0, peak_f = 0;
  long saturated = 0, n_e = 0;
  std::uint8_t counter = 0;
  const auto wall0 = std::chrono::steady_clock::now();
  for (long k = 0; k <= cycles; ++k) {
    const double t = static_cast<double>(k) * T;
    bus.setTime(static_cast<std::int64_t>(std::llround(t * 1e9)));
    // SYNC k: the drives apply the force received last cycle and sample their positions.
    counter = static_cast<std::uint8_t>(counter % can::kSyncCounterMax + 1);
    master.send(*can::encode(can::Sync{counter}));
    can::Frame fr;
    f_applied = f_pending;
    model::computeDynamics(plant, x.pose, x.twist, d);
    const Vec6 L_true = d.kin.L, Ld_true = d.Ldot;
    while (drives.receive(fr, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      if (!can::decodeSync(fr)) continue;
      for (std::uint8_t n = 1; n <= 6; ++n) {
        const double counts = (L_true(n - 1) - rig.legs.zero_length_m(n - 1)) / res;
        const auto pos = static_cast<std::int32_t>(std::llround(counts));
        drives.send(*can::encode(can::Tpdo1{n, 0x0027, pos}));
      }
    }
    // The controller: the six TPDO1 of this SYNC, then the law.
    Vec6 L_meas = Vec6::Zero();
    int got = 0;
    while (master.receive(fr, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      if (const auto p = can::decodeTpdo1(fr)) {
        L_meas(p->node - 1) = rig.legs.zero_length_m(p->node - 1) + p->position * res;
        ++got;
      }
    }
    if (got != 6) usage("lost TPDO1 frames on the in-memory bus");
    if (o.ideal_encoder) L_meas = L_true;
    const control::CtcOutput out = ctc.step(L_meas, t, *traj);
    if (out.status != control::CtcStatus::kOk) {
      std::fprintf(stderr, "stewart-loop: error: controller fault at t = %.4f s: %s\n", t,
                   control::toString(out.status));
      return 1;
    }
    saturated += out.saturated;
    for (std::uint8_t n = 1; n <= 6; ++n) {
      const double pm =
          std::clamp(std::round(out.force_N(n - 1) / rated * 1000.0), -32768.0, 32767.0);
      master.send(*can::encode(can::Rpdo1{n, 0x000F, static_cast<std::int16_t>(pm)}));
    }
    while (drives.receive(fr, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      if (const auto r = can::decodeRpdo1(fr)) {
        f_pending(r->node - 1) =
            o.ideal_force ? out.force_N(r->node - 1) : r->target_force * rated / 1000.0;
      }
    }
    // The error at this SYNC against the reference at t_k.
    model::DynamicsData dref;
    const control::Reference ref = traj->at(t);
    model::inverseKinematics(nominal, ref.pose, dref.kin);
    const Vec6 e = dref.kin.L - L_true;
    sum_e2 += e.squaredNorm();
    n_e += 6;
    max_e = std::max(max_e, e.cwiseAbs().maxCoeff());
    peak_f = std::max(peak_f, out.force_N.cwiseAbs().maxCoeff());
    if (csv) {
      std::fprintf(csv, "%.6f", t);
      const Vec6* cols[] = {&dref.kin.L, &L_true, &e, &Ld_true, &out.Ldot_est_m_s, &out.force_N};
      for (const Vec6* v : cols)
        for (int i = 0; i < 6; ++i) std::fprintf(csv, ",%.10g", (*v)(i));
      for (int i = 0; i < 6; ++i) std::fprintf(csv, ",%.10g", x.pose(i));
      std::fprintf(csv, ",%d\n", out.fk_iterations);
    }
    // The plant over [t_k, t_k+1] with the force applied since this SYNC.
    auto wrench = [&](double tt) {
      Vec6 w = Vec6::Zero();
      if (tt >= o.force_at) w(2) = o.force_z;
      return w;
    };
    for (int s = 0; s < substeps; ++s) {
      x = model::rk4Step(
          plant, x, t + s * h, h, [&](double, const model::DynamicsData&) { return f_applied; },
          wrench, d);
    }
    if (!x.pose.allFinite()) usage("the plant diverged");
  }
  if (csv) std::fclose(csv);
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const nlohmann::ordered_json j = {
      {"trajectory", traj->describe()},
      {"outer_loop", config::toString(rig.control.outer_loop)},
      {"kp", cc.gains.kp},
      {"kd", cc.gains.kd},
      {"rate_hz", rig.control.rate_hz},
      {"cycles", cycles + 1},
      {"rms_error_m", std::sqrt(sum_e2 / static_cast<double>(n_e))},
      {"max_error_m", max_e},
      {"peak_force_N", peak_f},
      {"saturated_cycles", saturated},
      {"wall_s", wall},
      {"realtime_factor", o.duration / wall},
      {"ideal_wire", o.ideal_encoder && o.ideal_force},
      {"predict", o.predict},
      {"payload_kg", o.payload},
  };
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) << '\n';
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError>(
      "stewart-loop", [&] { return run(parse(argc, argv)); });
}
