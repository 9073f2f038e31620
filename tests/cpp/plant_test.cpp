// The plant on the in-memory bus with the test as the master: the platform is held until all six
// drives are enabled, lockstep physics equals a direct RK4 integration of the same forces, the
// encoder quantisation, the actuator lag, zero force lets it fall onto the end stops, the
// scenario's events (wrench, payload, frozen encoder, dropped TPDO, muted heartbeat, drive
// fault) act at their times, and bus timing serializes frames at their worst-case bit times.
#include "stewart/plant/plant.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <vector>

#include "pdo_setup.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/config/config.hpp"
#include "stewart/control/ctc.hpp"
#include "stewart/plant/bus_timing.hpp"
#include "stewart/plant/loop_stats.hpp"

namespace stewart::plant {
namespace {

namespace cw = can::cia402::controlword;
using can::Frame;

config::RigConfig rig() {
  config::RigConfig r = config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
  r.plant.actuator_time_constant_s = 0.0;
  return r;
}

config::Scenario scenario(const std::string& text, const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name + ".toml";
  std::ofstream(path) << text;
  return config::loadScenario(path);
}

/// The test as the CANopen master of the plant, one 2 ms cycle per call (lockstep, or realtime
/// on the test's clock: each SYNC arrives at its cycle's time).
class Rig {
 public:
  explicit Rig(const config::RigConfig& r, const config::Scenario& sc = {}, bool lockstep = true)
      : cfg_(r),
        lockstep_(lockstep),
        master_(bus_.attach(1024)),
        ep_(bus_.attach(1024)),
        plant_(r, sc, lockstep, ep_) {
    plant_.powerOn(now_);
    for (std::uint8_t n = 1; n <= 6; ++n)
      for (const auto& w : test::rigPdoWrites(n))
        send(can::Sdo{n, true, can::SdoKind::kDownload, w.index, w.sub, w.value, w.size});
    frames();
    send(can::Nmt{can::NmtCommand::kStart, 0});
    frames();
  }
  void send(const can::Message& m) {
    master_.send(*can::encode(m));
    Frame f;
    while (ep_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      plant_.onFrame(f, now_);
  }
  std::vector<Frame> frames() {
    std::vector<Frame> out;
    Frame f;
    while (master_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      out.push_back(f);
    return out;
  }
  static constexpr std::uint16_t kNoRpdo = 0xFFFF;
  /// RPDOs for the nodes in [first, last] then SYNC; returns what the drives sent.
  std::vector<Frame> cycle(std::uint16_t controlword, const std::array<std::int16_t, 6>& pm,
                           int first = 1, int last = 6) {
    std::array<std::uint16_t, 6> cws;
    for (int n = 1; n <= 6; ++n)
      cws[static_cast<std::size_t>(n - 1)] = n >= first && n <= last ? controlword : kNoRpdo;
    return cycle(cws, pm);
  }
  /// One controlword per node (kNoRpdo: none), then SYNC.
  std::vector<Frame> cycle(const std::array<std::uint16_t, 6>& cws,
                           const std::array<std::int16_t, 6>& pm) {
    for (std::size_t i = 0; i < 6; ++i)
      if (cws[i] != kNoRpdo) send(can::Rpdo1{static_cast<std::uint8_t>(i + 1), cws[i], pm[i]});
    // Realtime: polled at each deadline up to the SYNC, as the process's loop wakes for them
    // (one call integrates at most Plant::passSubsteps()).
    const std::int64_t sync_ns = now_ + 2'000'000;
    for (int k = 0; !lockstep_ && k < 100'000; ++k) {
      const std::int64_t t = plant_.nextDeadline();
      if (t >= sync_ns) break;
      plant_.poll(std::max(t, now_));
    }
    now_ = sync_ns;
    counter_ = static_cast<std::uint8_t>(counter_ % can::kSyncCounterMax + 1);
    send(can::Sync{counter_});
    send(can::Heartbeat{can::kMasterNode, can::NmtState::kOperational});
    plant_.poll(now_);
    return frames();
  }
  void enable(const std::array<std::int16_t, 6>& pm, int first = 1, int last = 6) {
    for (std::uint16_t c : {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation})
      cycle(c, pm, first, last);
  }
  /// Per-mille commands that hold the platform at home (nominal statics, rounded).
  std::array<std::int16_t, 6> holding() const {
    model::DynamicsData d;
    const model::Vec6 f = model::staticForces(model::Model(cfg_.truth), cfg_.truth.home, d);
    std::array<std::int16_t, 6> pm{};
    for (int i = 0; i < 6; ++i)
      pm[static_cast<std::size_t>(i)] =
          static_cast<std::int16_t>(std::lround(f(i) / cfg_.drive.rated_force_N * 1000.0));
    return pm;
  }
  static std::vector<can::Tpdo1> tpdos(const std::vector<Frame>& fs) {
    std::vector<can::Tpdo1> out;
    for (const auto& f : fs)
      if (const auto t = can::decodeTpdo1(f)) out.push_back(*t);
    return out;
  }
  Plant& plant() { return plant_; }
  std::int64_t now() const { return now_; }

 private:
  config::RigConfig cfg_;
  bool lockstep_;
  can::MemoryBus bus_;
  can::MemoryEndpoint& master_;
  can::MemoryEndpoint& ep_;
  Plant plant_;
  std::int64_t now_ = 1'000'000'000;
  std::uint8_t counter_ = 0;
};

TEST(Plant, EncoderCountRoundsToTheNearestIncrementAndSaturates) {
  EXPECT_EQ(Plant::encoderCount(0.35 + 0.26240004, 0.35, 1e-7), 2624000);
  EXPECT_EQ(Plant::encoderCount(0.35 + 0.26240006, 0.35, 1e-7), 2624001);
  EXPECT_EQ(Plant::encoderCount(0.34, 0.35, 1e-7), -100000);
  EXPECT_EQ(Plant::encoderCount(1e6, 0.0, 1e-7), 2147483647);
}

TEST(Plant, HeldAtHomeUntilAllSixDrivesAreEnabled) {
  const config::RigConfig r = rig();
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm, 1, 5);  // five of six
  for (int k = 0; k < 20; ++k) rg.cycle(cw::kEnableOperation, pm, 1, 5);
  EXPECT_FALSE(rg.plant().released());
  EXPECT_EQ(rg.plant().state().pose, r.truth.home);
  for (std::uint16_t c : {cw::kShutdown, cw::kSwitchOn}) {
    rg.cycle({0x0F, 0x0F, 0x0F, 0x0F, 0x0F, c}, pm);
    EXPECT_FALSE(rg.plant().released());
  }
  EXPECT_EQ(rg.plant().state().pose, r.truth.home);
  rg.cycle({0x0F, 0x0F, 0x0F, 0x0F, 0x0F, 0x0F}, pm);
  EXPECT_TRUE(rg.plant().released());
  const auto t = Rig::tpdos(rg.cycle(cw::kEnableOperation, pm));
  ASSERT_EQ(t.size(), 6u);
  model::KinematicsData kin;
  model::inverseKinematics(model::Model(r.truth), r.truth.home, kin);
  for (const auto& p : t)
    EXPECT_NEAR(p.position, (kin.L(p.node - 1) - 0.35) / 1e-7, 1.0) << "node " << int(p.node);
}

/// The plant's free motion written out independently of plant_sim: per period of T [s], n equal
/// RK4 substeps (n = ceil(T / h_max)); the actuators follow the period's command f_cmd [N] from
/// f_act through their first-order lag tau [s] in closed form at every stage time. `x` and
/// `f_act` are advanced in place.
void integratePeriod(const model::Model& m, double T, double h_max, double tau,
                     const model::Vec6& f_cmd, model::Vec6& f_act, model::State& x,
                     model::DynamicsData& d) {
  const int n = std::max(1, static_cast<int>(std::ceil(T / h_max - 1e-9)));
  const double h = T / n;
  for (int s = 0; s < n; ++s) {
    const model::Vec6 f0 = f_act;
    auto lagged = [&](double t, const model::DynamicsData&) {
      return tau > 0.0 ? (f_cmd + (f0 - f_cmd) * std::exp(-t / tau)).eval() : f_cmd;
    };
    x = model::rk4Step(m, x, 0.0, h, lagged, d);
    f_act = tau > 0.0 ? (f_cmd + (f0 - f_cmd) * std::exp(-h / tau)).eval() : f_cmd;
  }
}

TEST(Plant, LockstepPhysicsEqualsDirectRk4WithTheQuantizedForcesAndTheExactLag) {
  config::RigConfig r = rig();
  r.plant.actuator_time_constant_s = 5e-4;
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm);  // released at the last SYNC: the actuators start at their targets
  ASSERT_TRUE(rg.plant().released());
  ASSERT_LT(r.plant.substep_s, 2e-3);  // several substeps per period, as shipped
  // The same integration, written here, with the per-mille forces times 0.5 N from rest at home:
  // the holding forces, then every 10 cycles 20 per-mille up or down on alternate legs.
  const model::Model m(r.truth);
  model::Vec6 f_act, f_cmd;
  for (int i = 0; i < 6; ++i) f_act(i) = pm[static_cast<std::size_t>(i)] * 0.5;
  f_cmd = f_act;
  model::State x{r.truth.home, model::Vec6::Zero()};
  model::DynamicsData d;
  auto cmd = pm;
  for (int k = 0; k < 100; ++k) {  // 0.2 s
    const auto t = Rig::tpdos(rg.cycle(cw::kEnableOperation, cmd));
    integratePeriod(m, 2e-3, r.plant.substep_s, 5e-4, f_cmd, f_act, x, d);
    model::inverseKinematics(m, x.pose, d.kin);
    ASSERT_EQ(t.size(), 6u);
    for (const auto& p : t)
      EXPECT_EQ(p.position, Plant::encoderCount(d.kin.L(p.node - 1), 0.35, 1e-7));
    // The RPDO sent with the next SYNC takes effect at the SYNC after it.
    for (int i = 0; i < 6; ++i) f_cmd(i) = cmd[static_cast<std::size_t>(i)] * 0.5;
    if (k % 10 == 9)
      for (std::size_t i = 0; i < 6; ++i)
        cmd[i] = static_cast<std::int16_t>(pm[i] +
                                           ((i + static_cast<std::size_t>(k / 10)) % 2 ? 20 : -20));
  }
  EXPECT_LT((rg.plant().state().pose - x.pose).cwiseAbs().maxCoeff(), 1e-12);
  const auto& f_plant = rg.plant().truth().force_N;
  EXPECT_LT((f_plant - f_act).cwiseAbs().maxCoeff(), 1e-9);
  // Holding forces rounded to 0.5 N do not hold an unstable platform: it has left home.
  EXPECT_GT((x.pose - r.truth.home).head<3>().norm(), 1e-6);
}

TEST(Plant, TheDefaultSubstepStaysWithinAHundredthOfACountOfATenMicrosecondReference) {
  // The shipped substep against 10 us substeps on the 10 mm circle for 4 s, in closed loop with
  // the CTC law on exact lengths and exact forces (no quantisation, so the two runs differ only
  // by the integration), with the actuator lag: the leg lengths at every SYNC agree within
  // 0.01 um, a tenth of an encoder count (the bound for the substep, docs/plant.md).
  const config::RigConfig r = config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
  const model::Model m(r.truth);
  const double T = 1.0 / r.control.rate_hz, tau = r.plant.actuator_time_constant_s;
  control::CtcConfig cc;
  cc.period_s = T;
  cc.gains = control::pdGains(r.control.pd.omega_r_rad_s, r.control.pd.xi);
  cc.max_force_N = r.drive.maxForceN();
  const control::CircleTrajectory circle(r.truth.home, 0.01, 2.0, 1.0);
  auto run = [&](double h_max) {
    std::vector<model::Vec6> L;
    model::DynamicsData d;
    model::State x{r.truth.home, model::Vec6::Zero()};
    model::Vec6 f_act = model::staticForces(m, x.pose, d), f_cmd = f_act;
    control::CtcController ctc(m, cc);
    model::inverseKinematics(m, x.pose, d.kin);
    ctc.start(d.kin.L, x.pose, f_act);
    for (int k = 0; k < 2000; ++k) {
      model::inverseKinematics(m, x.pose, d.kin);
      L.push_back(d.kin.L);
      const control::CtcOutput out = ctc.step(d.kin.L, k * T, circle);
      EXPECT_EQ(out.status, control::CtcStatus::kOk);
      integratePeriod(m, T, h_max, tau, f_cmd, f_act, x, d);
      f_cmd = out.force_N;  // acts from the next SYNC
    }
    return L;
  };
  const auto fine = run(1e-5), shipped = run(r.plant.substep_s);
  double worst = 0;
  for (std::size_t k = 0; k < fine.size(); ++k)
    worst = std::max(worst, (fine[k] - shipped[k]).cwiseAbs().maxCoeff());
  std::printf("substep %.0f us: max |L - L(10 us)| = %.3g m over 4 s\n", r.plant.substep_s * 1e6,
              worst);
  EXPECT_LT(worst, 1e-8);
  // The leg moves 6 mm on the circle: the comparison is not of two rests.
  double travel = 0;
  for (const auto& l : fine) travel = std::max(travel, (l - fine.front()).cwiseAbs().maxCoeff());
  EXPECT_GT(travel, 1e-3);
}

TEST(Plant, ActuatorLagIsFirstOrderWithTheConfiguredTimeConstant) {
  config::RigConfig r = rig();
  r.plant.actuator_time_constant_s = 1e-3;
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm);  // released at the last SYNC: the actuators start at their targets
  auto pm2 = pm;
  for (auto& v : pm2) v = static_cast<std::int16_t>(v + 100);  // a 50 N step of every target
  rg.cycle(cw::kEnableOperation, pm2);  // one period on the old target; the step acts from here
  Truth t = rg.plant().truth();
  for (int i = 0; i < 6; ++i) EXPECT_EQ(t.force_N(i), pm[static_cast<std::size_t>(i)] * 0.5);
  rg.cycle(cw::kEnableOperation, pm2);
  // One 2 ms period of zero-order-hold updates: f = f2 + (f1 - f2) exp(-T / tau).
  t = rg.plant().truth();
  for (int i = 0; i < 6; ++i) {
    const double f1 = pm[static_cast<std::size_t>(i)] * 0.5,
                 f2 = pm2[static_cast<std::size_t>(i)] * 0.5;
    EXPECT_NEAR(t.force_N(i), f2 + (f1 - f2) * std::exp(-2.0), 1e-9);
  }
}

TEST(Plant, ZeroForceFallsOntoTheRestPadsAndComesToRest) {
  // No brakes, and a fault reaction that switches the power stage off at once (0x605E = 0): a
  // leg that leaves its soft limit while falling is left free, so the platform falls onto the
  // pads (with the default 0x605E = 2 the drive would stop it on its ramp).
  config::RigConfig r = rig();
  r.plant.brake_holding_force_N = 0.0;
  Rig rg(r);
  for (std::uint8_t n = 1; n <= 6; ++n)
    rg.send(can::Sdo{n, true, can::SdoKind::kDownload, 0x605E, 0, 0, 2});
  rg.enable({0, 0, 0, 0, 0, 0});
  const double z0 = rg.plant().state().pose(2);
  for (int k = 0; k < 1000; ++k) rg.cycle(cw::kEnableOperation, {0, 0, 0, 0, 0, 0});  // 2 s
  const Truth t = rg.plant().truth();
  EXPECT_LT(t.pose(2), z0 - 0.01) << "the platform fell";
  EXPECT_LT(t.kinetic_J, 1e-3) << "and came to rest";
  // A pad or stop carrying the whole weight (platform 40 kg + six legs of 4 kg) sinks by m g / k.
  const double bound =
      (r.truth.m_p + 6 * (r.truth.m_d + r.truth.m_u)) * 9.81 / r.plant.end_stop_stiffness_N_per_m;
  model::KinematicsData kin;
  model::inverseKinematics(model::Model(r.truth), t.pose, kin);
  double lowest = 1e9;
  for (int i = 0; i < 6; ++i) {
    const double z =
        (r.truth.b[static_cast<std::size_t>(i)] + kin.l[static_cast<std::size_t>(i)])(2);
    lowest = std::min(lowest, z);
    EXPECT_GT(z, r.plant.rest_pad_z_m - bound) << "joint A" << i + 1 << " on or above the pads";
    EXPECT_GT(t.L(i), r.legs.zero_length_m(i) - bound);
    EXPECT_LT(t.L(i), r.legs.zero_length_m(i) + r.legs.stroke_m(i) + bound);
  }
  EXPECT_LT(lowest, r.plant.rest_pad_z_m) << "resting on the pads";
}

/// Writes the rig's quick stop deceleration (0x6085) to nodes first..last, as the master does.
void writeQuickStopDeceleration(Rig& rg, const config::RigConfig& r, int first = 1, int last = 6) {
  const auto decel = static_cast<std::uint32_t>(
      std::lround(r.drive.quick_stop_deceleration_m_per_s2 / r.drive.encoder_resolution_m));
  for (int n = first; n <= last; ++n)
    rg.send(
        can::Sdo{static_cast<std::uint8_t>(n), true, can::SdoKind::kDownload, 0x6085, 0, decel, 4});
}

/// A quick stop of all six drives while the platform rises: `rise` cycles with `extra`
/// per-mille more than holding on every leg, then quick stop until all six are disabled.
struct QuickStopRun {
  Truth t0, stopped;          ///< at the SYNC the stop began; when all were disabled
  model::Vec6 excursion;      ///< max |L - L(t0)| per leg during the stop [m]
  double decel_m_per_s2 = 0;  ///< 0x6085
  int cycles = 0, bound = 0;  ///< cycles until all disabled, and their bound
  bool disabled = false;
};

QuickStopRun quickStopWhileRising(Rig& rg, const config::RigConfig& r, int rise, int extra) {
  writeQuickStopDeceleration(rg, r);
  const auto pm = rg.holding();
  rg.enable(pm);
  auto up = pm;
  for (auto& x : up) x = static_cast<std::int16_t>(x + extra);
  for (int k = 0; k < rise; ++k) rg.cycle(cw::kEnableOperation, up);
  QuickStopRun q;
  // The quick stop takes effect at the next SYNC (synchronous RPDO); the legs' state there is
  // where the drives' ramps begin, from the velocity sampled at that SYNC.
  rg.cycle(cw::kQuickStop, up);
  q.t0 = rg.plant().truth();
  for (int n = 1; n <= 6; ++n)
    EXPECT_EQ(rg.plant().drive(n).powerState(), drive::State::kQuickStopActive);
  q.decel_m_per_s2 = rg.plant().drive(1).od().get(drive::obj::kQuickStopDeceleration) *
                     r.drive.encoder_resolution_m;
  // The drives disable when their brake reports closed: the ramp, then standstill (at most
  // one period to see it), then the closing time; their TPDO says so at the next SYNC.
  const double T = 2e-3, v_max = q.t0.Ldot.cwiseAbs().maxCoeff();
  q.bound = static_cast<int>(
                std::ceil((v_max / q.decel_m_per_s2 + T + r.plant.brake_close_delay_s) / T)) +
            2;
  q.excursion.setZero();
  auto disabled = [&] {
    for (int n = 1; n <= 6; ++n)
      if (rg.plant().drive(n).powerState() != drive::State::kSwitchOnDisabled) return false;
    return true;
  };
  while (!disabled() && q.cycles < 10 * q.bound) {
    rg.cycle(cw::kQuickStop, up);  // what the controller sends while it stops
    q.excursion = q.excursion.cwiseMax((rg.plant().truth().L - q.t0.L).cwiseAbs());
    ++q.cycles;
  }
  q.disabled = disabled();
  q.stopped = rg.plant().truth();
  return q;
}

/// Disabled, on the brakes: 1 s later every leg is where its brake closed (the constraint's
/// stabilisation leaves the integrator's round-off; 10 nm is a tenth of one encoder count), the
/// brakes carry the static leg forces, none slipped.
void expectHeldOnTheBrakes(Rig& rg, const config::RigConfig& r, const Truth& stopped) {
  for (int j = 0; j < 500; ++j) rg.cycle(cw::kDisableVoltage, rg.holding());
  const Truth later = rg.plant().truth();
  EXPECT_LT((later.L - stopped.L).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_EQ(later.force_N, model::Vec6::Zero()) << "the power stages are off";
  for (const BrakeState b : later.brake) EXPECT_EQ(b, BrakeState::kHolding);
  model::DynamicsData d;
  const model::Vec6 f_static = model::staticForces(model::Model(r.truth), later.pose, d);
  EXPECT_LT((later.brake_force_N - f_static).cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_EQ(rg.plant().stats().brake_slips, 0u);
  EXPECT_EQ(rg.plant().stats().brake_closings, 6u);
  EXPECT_LT(rg.plant().stats().brake_hold_drift_max_m, 1e-8);
}

TEST(Plant, AQuickStoppedLegFollowsItsRampExactlyThenItsBrakeHolds) {
  const config::RigConfig r = rig();
  Rig rg(r);
  writeQuickStopDeceleration(rg, r, 1, 1);
  const auto pm = rg.holding();
  rg.enable(pm);
  auto up = pm;
  for (auto& x : up) x = static_cast<std::int16_t>(x + 40);
  for (int k = 0; k < 3; ++k) rg.cycle(cw::kEnableOperation, up);
  // Node 1 quick stops, the others go on holding with forces: the ramp of one leg among legs
  // that follow forces needs only its own effective mass 1 / (A^-1)_11 times 0x6085, far below
  // 0x6072, so the drive follows it exactly.
  const std::array<std::uint16_t, 6> qs1 = {cw::kQuickStop, 0x0F, 0x0F, 0x0F, 0x0F, 0x0F};
  rg.cycle(qs1, pm);
  const Truth t0 = rg.plant().truth();
  ASSERT_EQ(rg.plant().drive(1).powerState(), drive::State::kQuickStopActive);
  const double a = r.drive.quick_stop_deceleration_m_per_s2, v0 = std::abs(t0.Ldot(0));
  ASSERT_GT(v0, 1e-3);
  const double T = 2e-3;
  const int bound = static_cast<int>(std::ceil((v0 / a + T + r.plant.brake_close_delay_s) / T)) + 2;
  int k = 0;
  double excursion = 0;
  while (rg.plant().drive(1).powerState() != drive::State::kSwitchOnDisabled && k < 10 * bound) {
    rg.cycle(qs1, pm);
    excursion = std::max(excursion, std::abs(rg.plant().truth().L(0) - t0.L(0)));
    ++k;
  }
  EXPECT_EQ(rg.plant().drive(1).powerState(), drive::State::kSwitchOnDisabled);
  EXPECT_LE(k, bound);
  EXPECT_EQ(rg.plant().stats().stop_saturations, 0u);
  // It stops at its ramp's distance v0^2 / (2 a) from where the stop began (the drive tracks
  // its velocity ramp), to round-off: the ramp's end ends a substep, so every substep's
  // acceleration is constant or smooth, which RK4 integrates exactly or to h^4 (with the end
  // inside a substep its stages sampled a deceleration the leg no longer had: 4.6e-9 m here).
  // Then the brake holds it there, carrying the leg's force, while the others hold the platform.
  EXPECT_NEAR(excursion, v0 * v0 / (2 * a), 1e-12) << "v0 " << v0;
  const Truth stopped = rg.plant().truth();
  EXPECT_EQ(stopped.brake[0], BrakeState::kHolding);
  for (int j = 0; j < 250; ++j) rg.cycle({cw::kDisableVoltage, 0x0F, 0x0F, 0x0F, 0x0F, 0x0F}, pm);
  EXPECT_LT(std::abs(rg.plant().truth().L(0) - stopped.L(0)), 1e-8);
  EXPECT_EQ(rg.plant().stats().brake_slips, 0u);
}

TEST(Plant, RampsThePlatformCannotFollowSaturateTheDrivesAndTheBrakesStillHold) {
  const config::RigConfig r = rig();
  Rig rg(r);
  // 10 ms with 20 N more than holding: the legs move at 15-30 mm/s, so their ramps end up to
  // 3 ms apart. Independent per-leg decelerations then ask for platform accelerations in the
  // direction of its largest joint-space mass (about 5300 kg at home, docs/plant.md), which
  // legs 1 and 6 (1.2 kN static of 1.5 kN) cannot give: the drives saturate, fall behind their
  // ramps and catch up; the legs overshoot their ramp distance; the brakes still close at
  // standstill and hold.
  const QuickStopRun q = quickStopWhileRising(rg, r, 5, 40);
  EXPECT_TRUE(q.disabled);
  EXPECT_GT(rg.plant().stats().stop_saturations, 0u);
  double overshoot = 0;
  for (int i = 0; i < 6; ++i) {
    const double v0 = std::abs(q.t0.Ldot(i));
    overshoot = std::max(overshoot, q.excursion(i) - v0 * v0 / (2 * q.decel_m_per_s2));
  }
  EXPECT_GT(overshoot, r.drive.encoder_resolution_m);
  expectHeldOnTheBrakes(rg, r, q.stopped);
}

TEST(Plant, ADisableAtOnceLeavesTheLegsFreeForTheBrakesClosingTimeThenTheyHold) {
  const config::RigConfig r = rig();
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm);
  for (int k = 0; k < 5; ++k) rg.cycle(cw::kEnableOperation, pm);
  const Truth t0 = rg.plant().truth();
  const int closing = static_cast<int>(std::lround(r.plant.brake_close_delay_s / 2e-3));
  // Disabled at this SYNC; the brakes are told to close at the first substep after it (the next
  // cycle's physics) and hold from the first substep at or after their closing time.
  rg.cycle(cw::kDisableVoltage, pm);
  for (int k = 0; k <= closing; ++k) {
    rg.cycle(cw::kDisableVoltage, pm);
    if (k < closing) {
      for (const BrakeState b : rg.plant().truth().brake)
        ASSERT_EQ(b, BrakeState::kOpen) << "cycle " << k;
    }
  }
  // The brakes close on falling legs: they slip (resisting with their holding force) until the
  // legs stop, then hold.
  const Truth closed = rg.plant().truth();
  for (const BrakeState b : closed.brake) EXPECT_NE(b, BrakeState::kOpen);
  const double t_c = r.plant.brake_close_delay_s;
  EXPECT_GT(t0.pose(2) - closed.pose(2), 0.1 * 9.81 * t_c * t_c / 2) << "it fell meanwhile";
  for (int k = 0; k < 250; ++k) rg.cycle(cw::kDisableVoltage, pm);
  const Truth held = rg.plant().truth();
  for (const BrakeState b : held.brake) EXPECT_EQ(b, BrakeState::kHolding);
  for (int k = 0; k < 500; ++k) rg.cycle(cw::kDisableVoltage, pm);
  EXPECT_LT((rg.plant().truth().L - held.L).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(Plant, ABrakeThatClosesOnAMovingLegSlipsUntilItStopsThenHolds) {
  // 1 ms of closing time: the power stages go off, the legs start to fall, and each brake
  // closes on a leg moving faster than the drive's standstill (one count per period). A brake
  // is no position lock at the moment it closes: it slips, stopping the leg with up to its
  // holding force, as a friction brake does, and holds where the leg came to a standstill.
  config::RigConfig r = rig();
  r.plant.brake_close_delay_s = 1e-3;
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm);
  for (int k = 0; k < 5; ++k) rg.cycle(cw::kEnableOperation, pm);
  for (int k = 0; k < 50; ++k) rg.cycle(cw::kDisableVoltage, pm);
  const double still_m_per_s = r.drive.encoder_resolution_m / 2e-3;
  const PlantStats& s = rg.plant().stats();
  EXPECT_GT(s.brake_close_speed_max_m_per_s, still_m_per_s);
  EXPECT_EQ(s.brake_closings, 6u);
  // Each closed on a moving leg and slipped; one that stopped first can slip again while the
  // others still move the platform (the legs are coupled through it).
  EXPECT_GE(s.brake_slips, 6u) << "every brake closed on a moving leg";
  EXPECT_GT(s.brake_slip_max_m, 0.0);
  // Locked only at the standstill, no holding brake let its leg move by an encoder count (the
  // earlier model locked the position as the brake closed and pulled the moving leg back to it:
  // 9.3 um here, 10.2 um in a catalog run of case 7).
  EXPECT_LT(s.brake_hold_drift_max_m, r.drive.encoder_resolution_m);
  const Truth held = rg.plant().truth();
  for (const BrakeState b : held.brake) EXPECT_EQ(b, BrakeState::kHolding);
  for (int k = 0; k < 500; ++k) rg.cycle(cw::kDisableVoltage, pm);
  EXPECT_LT((rg.plant().truth().L - held.L).cwiseAbs().maxCoeff(), 1e-8);
  std::printf("closing speed max %.3g m/s, slip max %.3g m, hold drift max %.3g m\n",
              s.brake_close_speed_max_m_per_s, s.brake_slip_max_m, s.brake_hold_drift_max_m);
}

struct GapRun {
  Truth truth;
  PlantStats stats;
  std::uint64_t sync_timeouts = 0;
};

/// Realtime, rising at 30 N over holding per leg; then the SYNCs stop, and the plant is polled
/// once 0.1 s later (a process the guest descheduled), or at every deadline it asked for.
GapRun syncGap(const config::RigConfig& r, bool woke_at_every_deadline) {
  Rig rg(r, {}, /*lockstep=*/false);
  auto pm = rg.holding();
  for (auto& x : pm) x = static_cast<std::int16_t>(x + 20);  // 20 per mille of 1.5 kN
  rg.enable(pm);
  for (int k = 0; k < 10; ++k) rg.cycle(cw::kEnableOperation, pm);
  const std::int64_t end = rg.now() + 100'000'000;
  std::int64_t t = rg.now();
  for (int k = 0; woke_at_every_deadline && k < 100'000; ++k) {
    t = std::max(t, rg.plant().nextDeadline());
    if (t >= end) break;
    rg.plant().poll(t);
  }
  // Back to back until caught up, as the process's loop does while its deadline has passed
  // (one call integrates at most Plant::passSubsteps()).
  for (int k = 0; k < 100'000; ++k) {
    rg.plant().poll(end);
    if (rg.plant().nextDeadline() > end) break;
  }
  GapRun g{rg.plant().truth(), rg.plant().stats(), 0};
  for (int n = 1; n <= 6; ++n) g.sync_timeouts += rg.plant().drive(n).counters().sync_timeouts;
  return g;
}

TEST(Plant, ADriveTimerThatExpiredWhileThePlantWasAwayActsAtItsOwnTime) {
  // The SYNC watchdog (3 periods, 6 ms) expires 6 ms into a 100 ms gap. A plant polled once at
  // the end integrates the gap as a plant woken at every deadline does: the last forces up to
  // the watchdog, the drives' quick stop from there (before, the stop acted from the gap's
  // start: the platform rose less).
  config::RigConfig r = rig();
  r.plant.sync_timeout_periods = 3;
  const GapRun woke = syncGap(r, true), late = syncGap(r, false);
  EXPECT_EQ(woke.sync_timeouts, 6u);
  EXPECT_EQ(late.sync_timeouts, 6u);
  EXPECT_GE(late.stats.timers_caught_up, 1u);
  EXPECT_EQ(late.stats.realtime_slips, 0u);  // the gap was caught up, not dropped
  EXPECT_EQ(late.stats.substeps, woke.stats.substeps);
  EXPECT_LT((late.truth.pose - woke.truth.pose).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((late.truth.L - woke.truth.L).cwiseAbs().maxCoeff(), 1e-12);
  for (const auto s : late.truth.drive_state) EXPECT_NE(s, drive::State::kOperationEnabled);
}

TEST(LoopStats, QuantilesAreBucketEdgesAndTheMaxKeepsWhatRanInIt) {
  LoopStats s;
  EXPECT_EQ(s.quantileNs(0.99), 0);
  PassParts big;
  big.substeps = 56;
  for (int k = 0; k < 98; ++k) s.record(20'000, {});  // 20 us: the first 50 us bucket
  s.record(1'230'000, {});
  s.record(30'500'000, big);
  EXPECT_EQ(s.passes(), 100u);
  EXPECT_EQ(s.quantileNs(0.5), 50'000);  // the upper edge of the 50 us bucket
  EXPECT_EQ(s.quantileNs(0.985), 1'250'000);
  EXPECT_EQ(s.quantileNs(1.0), 30'500'000);
  EXPECT_EQ(s.maxNs(), 30'500'000);
  EXPECT_EQ(s.maxParts().substeps, 56u);
}

/// The default rig with the drives' SYNC watchdog off: maxLagS() is one 2 ms period.
config::RigConfig realtimeRigWithoutSyncWatchdog() {
  config::RigConfig r = rig();
  r.plant.sync_timeout_periods = 0;
  return r;
}

/// Enabled on the holding forces, 5 cycles at rest, the frames so far read.
void holdEnabled(Rig& rg) {
  const auto pm = rg.holding();
  rg.enable(pm);
  for (int k = 0; k < 5; ++k) rg.cycle(cw::kEnableOperation, pm);
  rg.frames();
}

TEST(Plant, OneRealtimePollIntegratesAtMostOnePassAndAFreezeIsCaughtUpWithoutASlip) {
  // A 100 ms gap (the process descheduled) is caught up over several back-to-back calls, none
  // integrating more than passSubsteps(): the drives are back on the bus after each. Falling
  // behind by what a freeze left is no overrun: no slip, no EMCY.
  Rig rg(realtimeRigWithoutSyncWatchdog(), {}, /*lockstep=*/false);
  holdEnabled(rg);
  const std::int64_t end = rg.now() + 100'000'000;
  int calls = 0;
  for (; calls < 1000 && rg.plant().nextDeadline() <= end; ++calls) {
    const std::uint64_t before = rg.plant().stats().substeps;
    rg.plant().poll(end);
    EXPECT_LE(rg.plant().stats().substeps - before,
              static_cast<std::uint64_t>(rg.plant().passSubsteps()));
  }
  EXPECT_GE(calls, 100 / 2 / rg.plant().passSubsteps());  // 143 smooth substeps at least
  EXPECT_NEAR(rg.plant().time(), 0.01 + 0.1, 1e-3);       // 5 cycles + 3 to enable: about 10 ms
  EXPECT_GT(rg.plant().stats().passes_behind, 0u);
  EXPECT_EQ(rg.plant().stats().realtime_slips, 0u);
  for (const auto& f : rg.frames())
    EXPECT_FALSE(can::decodeEmcy(f)) << "EMCY 0x" << std::hex << f.id;
}

TEST(Plant, PhysicsThatCannotKeepRealTimeSlipsAndTheDrivesSayItOnce) {
  // Each call's wall time runs 20 ms ahead while a call integrates at most passSubsteps() (9
  // smooth substeps, 6.3 ms): the lag grows by over 13 ms a call, past maxLagS() (one 2 ms
  // period with the SYNC watchdog off) at the second call. The plant drops its lag (a slip),
  // and every drive sends EMCY 0xFF01 with the manufacturer bit, once for the whole episode.
  Rig rg(realtimeRigWithoutSyncWatchdog(), {}, /*lockstep=*/false);
  holdEnabled(rg);
  std::int64_t t = rg.now();
  for (int k = 0; k < 20; ++k) {
    t += 20'000'000;
    const std::uint64_t before = rg.plant().stats().substeps;
    rg.plant().poll(t);
    ASSERT_LE(rg.plant().stats().substeps - before,
              static_cast<std::uint64_t>(rg.plant().passSubsteps()));
  }
  const PlantStats& s = rg.plant().stats();
  EXPECT_GE(s.realtime_slips, 5u);
  EXPECT_EQ(s.overrun_episodes, 1u);
  EXPECT_GT(s.realtime_slipped_s, 0.2);
  EXPECT_DOUBLE_EQ(rg.plant().truth().slipped_s, s.realtime_slipped_s);
  std::array<int, 6> overruns{};
  for (const auto& f : rg.frames()) {
    // (The master's heartbeat stops with the test's cycles: its consumer timeouts, 0x8130.)
    const auto e = can::decodeEmcy(f);
    if (!e || e->error_code != drive::emcy::kPhysicsOverrun) continue;
    EXPECT_EQ(e->error_register & 0x81, 0x81);  // generic and manufacturer specific
    ++overruns[static_cast<std::size_t>(e->node - 1)];
  }
  for (int n : overruns) EXPECT_EQ(n, 1);
}

/// Six drives holding the platform at rest, then a quick stop of all six (a reaction of the
/// master at rest, catalog cases 5 and 21-24), on the guest's 2 ms substeps: the truth after the
/// stop, the largest platform excursion from where it began, the plant's counts.
struct RestStop {
  Truth truth;
  PlantStats stats;
  double excursion_m = 0;
};

RestStop quickStopAtRest(bool lockstep) {
  config::RigConfig r = rig();
  r.plant.substep_s = r.plant.contact_substep_s = 2e-3;  // the guest's (GUEST_RT)
  Rig rg(r, {}, lockstep);
  writeQuickStopDeceleration(rg, r);
  const auto pm = rg.holding();
  rg.enable(pm);
  for (int k = 0; k < 20; ++k) rg.cycle(cw::kEnableOperation, pm);
  rg.cycle(cw::kQuickStop, pm);  // takes effect at this SYNC: the ramps start from rest
  const Truth t0 = rg.plant().truth();
  RestStop out;
  for (int k = 0; k < 60; ++k) {
    rg.cycle(cw::kQuickStop, pm);
    out.excursion_m =
        std::max(out.excursion_m, (rg.plant().truth().pose.head<3>() - t0.pose.head<3>()).norm());
  }
  out.truth = rg.plant().truth();
  out.stats = rg.plant().stats();
  return out;
}

TEST(Plant, ARealtimeQuickStopEndsItsRampsAtTheirEndsAsLockstepDoes) {
  // From rest each ramp lasts a few µs (v0 / 0x6085, v0 under 1 mm/s). The realtime plant's
  // whole substeps used to straddle those ends: RK4 integrated 0x6085 for 2 ms, each leg in the
  // sign of its own speed, the constraint needed more than 0x6072, and the platform moved
  // 0.35 mm (0.45 µm in lockstep). Both modes take the same substeps, so they must agree to
  // round-off; lockstep's ramp is checked
  // against its analytic distance in AQuickStoppedLegFollowsItsRampExactlyThenItsBrakeHolds.
  const RestStop ls = quickStopAtRest(true), rt = quickStopAtRest(false);
  EXPECT_EQ(rt.stats.substeps, ls.stats.substeps);
  EXPECT_LT((rt.truth.pose - ls.truth.pose).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(std::abs(rt.excursion_m - ls.excursion_m), 1e-12);
  // Lockstep's own figure, as a scale: a leg at under 0.5 mm/s stops within a few substeps
  // (Baumgarte's decay, 0.375 per substep), a few µm at most.
  EXPECT_LT(ls.excursion_m, 5e-6);
  EXPECT_EQ(rt.stats.brake_slips, 0u);
}

TEST(Plant, AnOverloadedBrakeSlipsAndSaysSo) {
  config::RigConfig r = rig();
  Rig probe(r);
  const auto pm = probe.holding();
  // A holding force below the smallest static leg load: every brake slips once the power stages
  // are off, and the platform goes down through them.
  double f_min = 1e9;
  for (std::int16_t x : pm) f_min = std::min(f_min, std::abs(x * 0.5));
  r.plant.brake_holding_force_N = 0.5 * f_min;
  Rig rg(r);
  rg.enable(pm);
  for (int k = 0; k < 5; ++k) rg.cycle(cw::kEnableOperation, pm);
  const double z0 = rg.plant().truth().pose(2);
  bool slipping_seen = false;
  for (int k = 0; k < 500; ++k) {
    rg.cycle(cw::kDisableVoltage, pm);
    for (const BrakeState b : rg.plant().truth().brake)
      slipping_seen = slipping_seen || b == BrakeState::kSlipping;
  }
  EXPECT_TRUE(slipping_seen);
  EXPECT_GE(rg.plant().stats().brake_slips, 1u);
  EXPECT_GT(rg.plant().stats().brake_slip_max_m, 1e-3);
  EXPECT_LT(rg.plant().truth().pose(2), z0 - 0.01) << "it went down";
}

TEST(Plant, DisabledDriveAppliesNoForce) {
  const config::RigConfig r = rig();
  Rig rg(r);
  const auto pm = rg.holding();
  rg.enable(pm);
  rg.cycle(cw::kDisableVoltage, pm);
  EXPECT_EQ(rg.plant().drive(1).powerState(), drive::State::kSwitchOnDisabled);
  rg.cycle(cw::kDisableVoltage, pm);
  EXPECT_EQ(rg.plant().truth().force_N, model::Vec6::Zero());
}

TEST(Plant, WrenchAndPayloadEventsActAtTheirTimes) {
  const config::RigConfig r = rig();
  Rig plain(r);
  Rig pushed(r, scenario("[[event]]\nat_s = 0.1\nkind = \"wrench\"\nforce_N = [0, 0, 5]\n"
                         "duration_s = 0.05\n",
                         "wrench"));
  Rig loaded(r, scenario("[[event]]\nat_s = 0.1\nkind = \"payload\"\nmass_kg = 2.0\n"
                         "offset_m = [0.05, 0, 0]\n",
                         "payload"));
  const auto pm = plain.holding();
  for (Rig* rg : {&plain, &pushed, &loaded}) rg->enable(pm);
  for (int k = 0; k < 50; ++k)  // t = 0.1 s
    for (Rig* rg : {&plain, &pushed, &loaded}) rg->cycle(cw::kEnableOperation, pm);
  EXPECT_EQ(pushed.plant().state().pose, plain.plant().state().pose) << "nothing before 0.1 s";
  EXPECT_EQ(loaded.plant().state().pose, plain.plant().state().pose);
  for (int k = 0; k < 10; ++k)
    for (Rig* rg : {&plain, &pushed, &loaded}) rg->cycle(cw::kEnableOperation, pm);
  // 5 N up for 20 ms on ~52 kg of moving mass: about 1 mm/s more upward velocity.
  EXPECT_GT(pushed.plant().state().twist(2) - plain.plant().state().twist(2), 5e-4);
  EXPECT_LT(loaded.plant().state().twist(2) - plain.plant().state().twist(2), -1e-3);
  EXPECT_EQ(pushed.plant().stats().events_applied, 1u);
}

TEST(Plant, NodeFaultHooks) {
  const config::RigConfig r = rig();
  Rig rg(r, scenario(R"([[event]]
at_s = 0.02
kind = "freeze_encoder"
node = 2
[[event]]
at_s = 0.02
kind = "drop_tpdo"
node = 4
duration_s = 0.01
[[event]]
at_s = 0.02
kind = "drive_fault"
node = 5
code = 0x2310
[[event]]
at_s = 0.0
kind = "mute_heartbeat"
node = 6
)",
                     "hooks"));
  const auto pm = rg.holding();
  rg.enable(pm);
  std::vector<Frame> all;
  for (int k = 0; k < 100; ++k) {  // 0.2 s
    const auto fs = rg.cycle(cw::kEnableOperation, pm);
    all.insert(all.end(), fs.begin(), fs.end());
  }
  std::vector<std::int32_t> pos2;
  int tpdo4 = 0, hb6 = 0, hb1 = 0;
  std::vector<can::Emcy> emcy5;
  for (const auto& f : all) {
    if (const auto t = can::decodeTpdo1(f)) {
      if (t->node == 2) pos2.push_back(t->position);
      tpdo4 += t->node == 4;
    }
    if (const auto e = can::decodeEmcy(f); e && e->node == 5) emcy5.push_back(*e);
    hb6 += f.id == 0x706;
    hb1 += f.id == 0x701;
  }
  ASSERT_EQ(pos2.size(), 100u);
  EXPECT_NE(pos2[0], pos2[9]) << "moving before the event";
  for (std::size_t k = 11; k < pos2.size(); ++k) EXPECT_EQ(pos2[k], pos2[10]) << "frozen";
  EXPECT_EQ(tpdo4, 95) << "five SYNCs (10 ms) without node 4's TPDO";
  ASSERT_GE(emcy5.size(), 1u);
  EXPECT_EQ(emcy5[0].error_code, 0x2310);
  EXPECT_EQ(rg.plant().drive(5).powerState(), drive::State::kFault);
  EXPECT_EQ(hb6, 0);
  EXPECT_EQ(hb1, 2) << "0.2 s at 0x1017 = 100 ms";
}

TEST(BusTiming, FramesWaitForTheirBitTimesOneAfterAnother) {
  config::BusConfig bus;
  Frame tpdo;
  tpdo.id = 0x181;
  tpdo.len = 6;
  EXPECT_EQ(frameTimeNs(tpdo, bus), 115'000);  // 55 + 10 x 6 bits at 1 Mbit/s
  Frame hb;
  hb.id = 0x701;
  hb.len = 1;
  EXPECT_EQ(frameTimeNs(hb, bus), 65'000);
  can::MemoryBus mb;
  can::MemoryEndpoint& rx = mb.attach();
  can::MemoryEndpoint& tx = mb.attach();
  BusTimedTransport timed(tx, bus);
  timed.setNow(1'000'000);
  for (int n = 1; n <= 6; ++n) {
    tpdo.id = 0x180u + static_cast<std::uint32_t>(n);
    ASSERT_EQ(timed.send(tpdo), can::SendStatus::kOk);
  }
  EXPECT_EQ(timed.nextRelease(), 1'115'000);
  Frame f;
  timed.pump(1'114'999);
  EXPECT_EQ(rx.receive(f, std::chrono::nanoseconds::zero()), can::ReceiveStatus::kTimeout);
  timed.pump(1'344'999);  // just before the third frame's end: two frames
  int got = 0;
  while (rx.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) ++got;
  EXPECT_EQ(got, 2);
  EXPECT_EQ(timed.nextRelease(), 1'345'000);
  // The six TPDOs take 690 us: the last one is out at 1.69 ms.
  timed.pump(1'689'999);
  timed.pump(1'690'000);
  while (rx.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) ++got;
  EXPECT_EQ(got, 6);
  // A frame sent after the bus went idle starts at its own request time.
  timed.setNow(5'000'000);
  timed.send(hb);
  EXPECT_EQ(timed.nextRelease(), 5'065'000);
}

// A clock that moves 7 us on at each read: the time one send takes on it.
std::int64_t g_fake_now_ns = 0;
std::int64_t fakeClockNs() {
  g_fake_now_ns += 7'000;
  return g_fake_now_ns;
}

TEST(BusTiming, ALatenessReadOnTheClockIncludesTheSendItself) {
  config::BusConfig bus;
  Frame tpdo;
  tpdo.id = 0x181;
  tpdo.len = 6;
  can::MemoryBus mb;
  can::MemoryEndpoint& rx = mb.attach();
  can::MemoryEndpoint& tx = mb.attach();
  BusTimedTransport timed(tx, bus, &fakeClockNs);
  timed.setNow(0);
  ASSERT_EQ(timed.send(tpdo), can::SendStatus::kOk);  // released at 115 us
  ASSERT_EQ(timed.send(tpdo), can::SendStatus::kOk);  // released at 230 us
  // Pumped 3 us late for the second frame; the clock reads 237 and 244 us after the sends.
  g_fake_now_ns = 230'000;
  timed.pump(233'000);
  Frame f;
  int got = 0;
  while (rx.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) ++got;
  EXPECT_EQ(got, 2);
  const BusTimingStats& s = timed.timingStats();
  EXPECT_EQ(s.frames, 2u);
  EXPECT_EQ(s.late_max_ns, 237'000 - 115'000);
  EXPECT_DOUBLE_EQ(s.late_sum_ns, (237'000 - 115'000) + (244'000 - 230'000));
  EXPECT_EQ(s.late_us_histogram[14], 1u) << "14 us late: the bucket [14, 15) us";
  EXPECT_EQ(s.late_us_histogram[122], 1u);
}

}  // namespace
}  // namespace stewart::plant

namespace stewart::plant {
namespace {

TEST(Plant, AnEventShorterThanASubstepLeavesNoTrace) {
  const config::RigConfig r = rig();
  // 10 us of 5 N inside one 100 us substep: begun and over at the same check.
  Rig brief(r, scenario("[[event]]\nat_s = 0.01003\nkind = \"wrench\"\nforce_N = [0, 0, 5]\n"
                        "duration_s = 1e-5\n",
                        "brief"));
  Rig plain(r);
  const auto pm = plain.holding();
  brief.enable(pm);
  plain.enable(pm);
  for (int k = 0; k < 20; ++k) {
    brief.cycle(cw::kEnableOperation, pm);
    plain.cycle(cw::kEnableOperation, pm);
  }
  EXPECT_EQ(brief.plant().state().pose, plain.plant().state().pose);
  EXPECT_EQ(brief.plant().stats().events_applied, 1u);
}

}  // namespace
}  // namespace stewart::plant
