// The controller application (firmware/core) against the plant's drives and dynamics on the
// in-memory bus (sil::SilRig, as stewart-sil runs it): boot and enable in the cycles the CiA 402
// sequence needs, the TPDO deadline from the bus budget, the supervisor's reactions after exactly
// the configured number of cycles and not one before, no re-enable without an explicit fault
// reset, the safe stop, and the fault record.
#include "stewart/controller/controller.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <memory>
#include <string>

#include "stewart/can/cia402.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/sil/sil_rig.hpp"

namespace stewart::controller {
namespace {

using can::cia402::State;
namespace fault = control::fault;

config::RigConfig rig() {
  return config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
}

config::Scenario scenario(const std::string& text, const std::string& name) {
  if (text.empty()) return {};
  const std::string path = ::testing::TempDir() + "/" + name + ".toml";
  std::ofstream(path) << text;
  return config::loadScenario(path);
}

/// A rig with a hold trajectory at home, booted.
struct Rig {
  explicit Rig(const config::RigConfig& r, const std::string& events = "",
               const std::string& name = "none")
      : cfg(r),
        settings(settingsFor(r)),
        nominal(r.nominal),
        hold(r.nominal.home),
        sim(std::make_unique<sil::SilRig>(r, scenario(events, name), settings, nominal, hold)) {
    EXPECT_TRUE(sim->boot()) << sim->controller().error();
  }
  const CycleRecord& cycle() { return sim->cycle(); }
  Controller& ctl() { return sim->controller(); }
  config::RigConfig cfg;
  Settings settings;
  model::Model nominal;
  control::HoldTrajectory hold;
  std::unique_ptr<sil::SilRig> sim;
};

TEST(ControllerSettings, TpdoDeadlineIsTheBusTimeOfSyncAndSixTpdosPlusTheDriveResponse) {
  config::RigConfig r = rig();
  // spec.md: 55 + 10 n bits worst case; SYNC (1 byte) 65 bits, TPDO1 (6 bytes) 115 bits each:
  // 755 bits = 755 us at 1 Mbit/s, plus controller.drive_response_s (250 us).
  EXPECT_EQ(settingsFor(r).tpdo_deadline_ns, 755'000 + 250'000);
  r.bus.nominal_bitrate_bps = 500'000;
  EXPECT_EQ(settingsFor(r).tpdo_deadline_ns, 1'510'000 + 250'000);
  // The master's objects come from the legs and drives.
  const Settings s = settingsFor(rig());
  EXPECT_EQ(s.master.period_us, 2000u);
  EXPECT_EQ(s.master.rated_force_mN, 500'000u);
  // 0x607D: the stroke limits widened by legs.drive_limit_margin_m (5 mm) toward the end stops.
  EXPECT_EQ(s.master.limit_min[0], 50'000);     // (0.36 - 0.005 - 0.35) m / 0.1 um
  EXPECT_EQ(s.master.limit_max[5], 4'950'000);  // (0.84 + 0.005 - 0.35) m / 0.1 um
}

TEST(Controller, EnablesInFourSyncsAndHoldsHomeWithoutFaults) {
  Rig rg(rig());
  // SYNC 1: switch on disabled -> shutdown; 2: ready -> switch on; 3: switched on -> enable;
  // SYNC 4 reports operation enabled: the law takes over there.
  for (int k = 1; k <= 3; ++k) EXPECT_EQ(rg.cycle().state, RunState::kEnabling) << k;
  const CycleRecord& r = rg.cycle();
  EXPECT_EQ(r.state, RunState::kRunning);
  EXPECT_EQ(rg.ctl().runStartCycle(), 4);
  EXPECT_TRUE(rg.sim->plant().released());
  for (int k = 0; k < 500; ++k) {
    const CycleRecord& c = rg.cycle();
    ASSERT_EQ(c.state, RunState::kRunning) << c.cycle;
    ASSERT_EQ(c.faults, 0) << c.cycle;
    ASSERT_EQ(c.tpdo_missing, 0);
  }
  for (int n = 1; n <= 6; ++n)
    EXPECT_EQ(rg.sim->plant().drive(n).powerState(), State::kOperationEnabled);
}

TEST(Controller, EnableTimeoutFailsNamingEachDriveAndQuickStops) {
  config::RigConfig r = rig();
  r.controller.enable_timeout_s = 0.002;  // one cycle; the sequence needs four SYNCs
  Rig rg(r);
  EXPECT_EQ(rg.cycle().state, RunState::kEnabling);
  const CycleRecord& c = rg.cycle();
  EXPECT_EQ(c.state, RunState::kFailed);
  for (std::uint16_t cw : c.controlword) EXPECT_EQ(cw, can::cia402::controlword::kQuickStop);
  const std::string e = rg.ctl().error();
  EXPECT_NE(e.find("enable sequence not done within 1 cycles"), std::string::npos) << e;
  EXPECT_NE(e.find("node 6 ready to switch on"), std::string::npos) << e;
  EXPECT_TRUE(rg.ctl().finished());
}

/// Runs until the first cycle whose record has `fault_bit`; returns that cycle number.
std::int64_t firstFaultCycle(Rig& rg, std::uint16_t fault_bit, int max_cycles) {
  for (int k = 0; k < max_cycles; ++k) {
    const CycleRecord& c = rg.cycle();
    if (c.faults & fault_bit) return c.cycle;
    EXPECT_NE(c.state, RunState::kReacting) << "reacted before the fault at cycle " << c.cycle;
  }
  return -1;
}

TEST(Controller, HeartbeatLossReactsAfterTheConfiguredCyclesAndNotBefore) {
  config::RigConfig r = rig();
  r.supervisor.heartbeat_lost_cycles = 3;
  Rig rg(r, "[[event]]\nat_s = 0.1\nkind = \"mute_heartbeat\"\nnode = 3\n", "mute");
  const std::int64_t k0 = firstFaultCycle(rg, fault::kHeartbeatLost, 1000);
  ASSERT_GT(k0, 0);
  // The last heartbeat left in (0.1 s - 100 ms, 0.1 s]; the master declares the loss once
  // 250 ms have passed without one, at the next poll (each cycle).
  const double t0 = static_cast<double>(k0 - rg.ctl().runStartCycle()) * 0.002;
  EXPECT_GT(t0, 0.1 - 0.1 + 0.25);
  EXPECT_LE(t0, 0.1 + 0.25 + 0.002);
  EXPECT_EQ(rg.ctl().last().state, RunState::kRunning);  // 1 of 3
  EXPECT_EQ(rg.cycle().state, RunState::kRunning);       // 2 of 3
  const CycleRecord& c = rg.cycle();                     // 3 of 3
  EXPECT_EQ(c.state, RunState::kReacting);
  EXPECT_EQ(c.cause, fault::kHeartbeatLost);
  EXPECT_EQ(rg.ctl().supervisor().verdict().latched_cycle, k0 + 2);
  for (std::uint16_t cw : c.controlword) EXPECT_EQ(cw, can::cia402::controlword::kQuickStop);
}

TEST(Controller, MissingTpdosWithinTheToleranceAreBridgedBeyondItReacted) {
  config::RigConfig r = rig();
  r.supervisor.missing_tpdo_cycles = 3;
  {
    // Two missing cycles (4 ms at 500 Hz) < 3: bridged by the prediction, no reaction.
    Rig rg(r, "[[event]]\nat_s = 0.2\nkind = \"drop_tpdo\"\nnode = 4\nduration_s = 0.004\n", "d2");
    int missing = 0;
    for (int k = 0; k < 300; ++k) {
      const CycleRecord& c = rg.cycle();
      missing += (c.tpdo_missing & 0x08) != 0;
      ASSERT_NE(c.state, RunState::kReacting) << c.cycle;
    }
    EXPECT_EQ(missing, 2);
  }
  {
    Rig rg(r, "[[event]]\nat_s = 0.2\nkind = \"drop_tpdo\"\nnode = 4\nduration_s = 0.02\n", "d10");
    const std::int64_t k0 = firstFaultCycle(rg, fault::kMissingTpdo, 300);
    ASSERT_GT(k0, 0);
    EXPECT_EQ(rg.cycle().state, RunState::kRunning);
    const CycleRecord& c = rg.cycle();
    EXPECT_EQ(c.state, RunState::kReacting);
    EXPECT_EQ(c.cause, fault::kMissingTpdo);
  }
}

/// Enables (four SYNCs), then runs `cycles` cycles that must all be running and fault-free.
void runClean(Rig& rg, int cycles) {
  for (int k = 0; k < 4; ++k) rg.cycle();
  for (int k = 0; k < cycles; ++k) {
    const CycleRecord& c = rg.cycle();
    ASSERT_EQ(c.state, RunState::kRunning) << c.cycle;
    ASSERT_EQ(c.faults, 0) << c.cycle;
  }
}

TEST(Controller, ABootUpFromARunningDriveReactsAtOnceAndNoFaultResetBringsItBack) {
  // A foreign NMT reset (or a drive rebooting) shows as its boot-up: the drive is back at its
  // power-on defaults (PDO mapping, 0x6007, limits), so the rig must not go on with it.
  Rig rg(rig());
  runClean(rg, 50);
  rg.ctl().onFrame(*can::encode(can::Heartbeat{3, can::NmtState::kBootUp}), rg.sim->now());
  const CycleRecord& c = rg.cycle();  // drive_nmt_cycles = 1: this cycle
  EXPECT_EQ(c.state, RunState::kReacting);
  EXPECT_EQ(c.cause, fault::kDriveNmt);
  EXPECT_EQ(c.nmt_lost, 0x04);
  EXPECT_EQ(rg.ctl().master().counters().unexpected_nmt, 1u);
  for (int k = 0; k < 100; ++k) rg.cycle();
  EXPECT_FALSE(rg.ctl().resetFaults());
  EXPECT_NE(std::string(rg.ctl().resetRefusal()).find("left operational"), std::string::npos)
      << rg.ctl().resetRefusal();
}

TEST(Controller, ADriveLeavingOperationEnabledOnItsOwnReactsInTheCycleItsStatuswordShowsIt) {
  // Safe torque off on node 3 at 0.2 s: no EMCY, no fault; only its statusword tells.
  Rig rg(rig(), "[[event]]\nat_s = 0.2\nkind = \"sto\"\nnode = 3\n", "sto");
  const std::int64_t k0 = firstFaultCycle(rg, fault::kDriveDisabled, 400);
  ASSERT_GT(k0, 0);
  const CycleRecord& c = rg.ctl().last();  // drive_disabled_cycles = 1: that cycle
  EXPECT_EQ(c.state, RunState::kReacting);
  EXPECT_EQ(c.cause, fault::kDriveDisabled);
  EXPECT_EQ(c.drive_disabled, 0x04);
  EXPECT_EQ(can::cia402::stateOf(c.statusword[2]), can::cia402::State::kSwitchOnDisabled);
  EXPECT_EQ(rg.ctl().master().counters().emcys, 0u);
  // Held in the reaction: the quick stop of the others is not a second "drive disabled".
  for (int k = 0; k < 50; ++k) EXPECT_EQ(rg.cycle().drive_disabled, 0) << k;
}

TEST(Controller, BusOffIsABusDownFaultUntilTheRestartAndTheResetThenWorks) {
  Rig rg(rig());
  runClean(rg, 50);
  rg.ctl().onBusState(can::BusState::kPassive);  // error passive: counted, not a fault
  EXPECT_EQ(rg.cycle().faults, 0);
  rg.ctl().onBusState(can::BusState::kBusOff);
  const CycleRecord& c = rg.cycle();  // bus_down_cycles = 1
  EXPECT_TRUE(c.bus_down);
  EXPECT_EQ(c.state, RunState::kReacting);
  EXPECT_EQ(c.cause, fault::kBusDown);
  for (int k = 0; k < 20; ++k) EXPECT_TRUE(rg.cycle().bus_down);
  EXPECT_FALSE(rg.ctl().resetFaults()) << "refused while bus-off";
  rg.ctl().onBusState(can::BusState::kActive);  // the controller restarted
  for (int k = 0; k < 5; ++k) EXPECT_FALSE(rg.cycle().bus_down);
  EXPECT_TRUE(rg.ctl().resetFaults()) << rg.ctl().resetRefusal();
  const auto& bc = rg.ctl().busStateCounters();
  EXPECT_EQ(bc.passives, 1u);
  EXPECT_EQ(bc.bus_offs, 1u);
  EXPECT_EQ(bc.restarts, 1u);
}

TEST(Controller, AnInterfaceGoneDownIsABusDownFaultInThatCycle) {
  Rig rg(rig());
  runClean(rg, 50);
  rg.ctl().onNetworkDown();
  const CycleRecord& c = rg.cycle();
  EXPECT_TRUE(c.bus_down);
  EXPECT_EQ(c.cause, fault::kBusDown);
  EXPECT_FALSE(rg.cycle().bus_down) << "the sends went out again: up";
  EXPECT_EQ(rg.ctl().busStateCounters().net_downs, 1u);
}

TEST(Controller, ASecondSyncProducerReactsInTheCycleItIsSeen) {
  Rig rg(rig());
  runClean(rg, 50);
  rg.ctl().onFrame(*can::encode(can::Sync{9}), rg.sim->now());
  const CycleRecord& c = rg.cycle();  // foreign_sync_cycles = 1
  EXPECT_EQ(c.foreign_syncs, 1);
  EXPECT_EQ(c.state, RunState::kReacting);
  EXPECT_EQ(c.cause, fault::kForeignSync);
  EXPECT_EQ(rg.ctl().master().counters().foreign_syncs, 1u);
}

TEST(Controller, MoreTpdo1sThanSyncsFromANodeReactAfterTheConfiguredCycles) {
  // A third node forges node 2's TPDO1 once per cycle (conflicting_tpdo_cycles = 2).
  Rig rg(rig());
  runClean(rg, 50);
  const auto forge = [&rg] {
    const TpdoNode& d = rg.ctl().tpdoIntake().node(2);
    rg.ctl().onFrame(*can::encode(can::Tpdo1{2, d.statusword, d.position + 5000}), rg.sim->now());
  };
  forge();
  const CycleRecord& c1 = rg.cycle();
  EXPECT_EQ(c1.tpdo_conflict, 0x02);
  EXPECT_EQ(c1.state, RunState::kRunning) << "1 of 2";
  forge();
  const CycleRecord& c2 = rg.cycle();
  EXPECT_EQ(c2.state, RunState::kReacting);
  EXPECT_EQ(c2.cause, fault::kConflictingTpdo);
}

TEST(Controller, AnOldMissDoesNotHideAForgedTpdo1) {
  // Node 2's TPDO1 lost once at 0.2 s (a miss no late frame made up for); forged frames long
  // after it (the credit lasts missing_tpdo_cycles + 1 = 3 cycles) are caught as soon as ever.
  Rig rg(rig(), "[[event]]\nat_s = 0.2\nkind = \"drop_tpdo\"\nnode = 2\nduration_s = 0.002\n",
         "lost1");
  int missed = 0;
  for (int k = 0; k < 4 + 200; ++k) {
    const CycleRecord& c = rg.cycle();
    ASSERT_NE(c.state, RunState::kReacting);
    missed += (c.tpdo_missing & 0x02) != 0;
  }
  ASSERT_EQ(missed, 1);
  const auto forge = [&rg] {
    const TpdoNode& d = rg.ctl().tpdoIntake().node(2);
    rg.ctl().onFrame(*can::encode(can::Tpdo1{2, d.statusword, d.position + 5000}), rg.sim->now());
  };
  forge();
  EXPECT_EQ(rg.cycle().tpdo_conflict, 0x02);
  forge();
  EXPECT_EQ(rg.cycle().state, RunState::kReacting);
}

TEST(Controller, ALateTpdo1MakesUpForItsMissAndIsNoConflict) {
  // Node 4's TPDO1 of one cycle does not come in time and arrives after the deadline: the next
  // cycle's look at the counts sees two frames after none, one per SYNC overall.
  Rig rg(rig(), "[[event]]\nat_s = 0.2\nkind = \"drop_tpdo\"\nnode = 4\nduration_s = 0.002\n",
         "late1");
  for (int k = 0; k < 300; ++k) {
    const CycleRecord& c = rg.cycle();
    if (c.tpdo_missing & 0x08) {
      const TpdoNode& d = rg.ctl().tpdoIntake().node(4);
      rg.ctl().onFrame(*can::encode(can::Tpdo1{4, d.statusword, d.position}), rg.sim->now());
    }
    ASSERT_EQ(c.tpdo_conflict, 0) << c.cycle;
    ASSERT_NE(c.state, RunState::kReacting) << c.cycle;
  }
  EXPECT_EQ(rg.ctl().tpdoIntake().node(4).frames, rg.ctl().tpdoIntake().node(3).frames);
}

/// Rest pads `below_m` under the lowest platform joint at home, so a quick stop ends close to home.
config::RigConfig padsJustBelowHome(double below_m) {
  config::RigConfig r = rig();
  const model::Model m(r.truth);
  model::KinematicsData kin;
  model::inverseKinematics(m, r.truth.home, kin);
  double lowest = 1e9;
  for (std::size_t i = 0; i < 6; ++i) lowest = std::min(lowest, (r.truth.b[i] + kin.l[i])(2));
  r.plant.rest_pad_z_m = lowest - below_m;
  return r;
}

TEST(Controller, ReEnablesOnlyAfterAnExplicitFaultReset) {
  Rig rg(padsJustBelowHome(0.002),
         "[[event]]\nat_s = 0.1\nkind = \"mute_heartbeat\"\nnode = 2\nduration_s = 0.3\n",
         "mute_short");
  ASSERT_GT(firstFaultCycle(rg, fault::kHeartbeatLost, 1000), 0);
  ASSERT_EQ(rg.ctl().state(), RunState::kReacting);
  // While the fault is present the reset is refused.
  EXPECT_FALSE(rg.ctl().resetFaults());
  EXPECT_NE(std::string(rg.ctl().resetRefusal()).find("still present"), std::string::npos)
      << rg.ctl().resetRefusal();
  // 1 s later the heartbeat is back and the drives are disabled; nothing re-enables them.
  for (int k = 0; k < 500; ++k) {
    const CycleRecord& c = rg.cycle();
    ASSERT_EQ(c.state, RunState::kReacting);
    for (std::uint16_t sw : c.statusword)
      ASSERT_NE(can::cia402::stateOf(sw), State::kOperationEnabled) << c.cycle;
  }
  EXPECT_EQ(rg.ctl().last().faults, 0);
  ASSERT_TRUE(rg.ctl().resetFaults()) << rg.ctl().resetRefusal();
  RunState st = RunState::kEnabling;
  for (int k = 0; k < 10 && st != RunState::kRunning; ++k) st = rg.cycle().state;
  EXPECT_EQ(st, RunState::kRunning);
  for (int k = 0; k < 250; ++k) {
    const CycleRecord& c = rg.cycle();
    ASSERT_EQ(c.state, RunState::kRunning) << c.cycle << " " << control::faultName(c.cause);
  }
  for (int n = 1; n <= 6; ++n)
    EXPECT_EQ(rg.sim->plant().drive(n).powerState(), State::kOperationEnabled);
}

TEST(Controller, FaultResetRefusedWhereHoldingNeedsMoreThanTheForceLimit) {
  // A rig without holding brakes and the default pads: after the quick stop the drives disable,
  // the platform falls 0.12 m and tilts; holding that pose needs ~2.6 kN.
  config::RigConfig r = rig();
  r.plant.brake_holding_force_N = 0.0;
  Rig rg(r, "[[event]]\nat_s = 0.1\nkind = \"mute_heartbeat\"\nnode = 2\nduration_s = 0.3\n",
         "mute_fall");
  ASSERT_GT(firstFaultCycle(rg, fault::kHeartbeatLost, 1000), 0);
  for (int k = 0; k < 1000; ++k) rg.cycle();
  EXPECT_FALSE(rg.ctl().resetFaults());
  EXPECT_NE(std::string(rg.ctl().resetRefusal()).find("above the 1500 N limit"), std::string::npos)
      << rg.ctl().resetRefusal();
  EXPECT_EQ(rg.ctl().state(), RunState::kReacting);
}

TEST(Controller, FaultResetRefusedWhileAJumpIsStillInTheCountAcceptedOnceItIsGone) {
  // Node 5's 0x6064 reads 6.6 mm off for 0.3 s (150 SYNCs at 500 Hz): implausible after 2
  // cycles, the drives stop. At rest the supervisor has no prediction to judge the count by, so
  // the reset itself holds each length against its reference when the law last ran: 6.6 mm is
  // more than a stop from rest moves a leg (the law's tracking error and the 1 mm one-cycle
  // bound, at rest). Once the count is true again the same reset is accepted.
  Rig rg(rig(),
         "[[event]]\nat_s = 0.1\nkind = \"encoder_jump\"\nnode = 5\njump_m = 0.0066\n"
         "duration_s = 0.3\n",
         "jump_reset");
  ASSERT_GT(firstFaultCycle(rg, fault::kImplausiblePosition, 1000), 0);
  for (int k = 0; k < 50; ++k) rg.cycle();  // stopped, the jump still on (0.1 s of 0.3)
  ASSERT_EQ(rg.ctl().state(), RunState::kReacting);
  EXPECT_FALSE(rg.ctl().resetFaults());
  const std::string why = rg.ctl().resetRefusal();
  EXPECT_NE(why.find("leg 5 measures"), std::string::npos) << why;
  EXPECT_NE(why.find("from its reference when the law last ran"), std::string::npos) << why;
  EXPECT_EQ(rg.ctl().state(), RunState::kReacting);
  for (int k = 0; k < 150; ++k) rg.cycle();  // the jump is over
  EXPECT_TRUE(rg.ctl().resetFaults()) << rg.ctl().resetRefusal();
  int k = 0;
  while (rg.cycle().state != RunState::kRunning && k < 100) ++k;
  EXPECT_EQ(rg.ctl().state(), RunState::kRunning);
}

TEST(Controller, SafeStopSlowsDownUnderTheLawThenQuickStopsDrivesAtRestOntoTheirBrakes) {
  const config::RigConfig r = rig();
  Rig rg(r);
  for (int k = 0; k < 100; ++k) rg.cycle();
  const model::Vec6 pose0 = rg.sim->plant().state().pose;
  rg.ctl().requestStop();
  // 1. The controlled slowdown: enabled, under the law, for stop_slowdown_s and the outer loop's
  // settling time 4 / sqrt(K_P).
  const double T = 1.0 / r.control.rate_hz;
  const double settle_s = 4.0 / std::sqrt(rg.ctl().settings().ctc.gains.kp);
  const int slow = static_cast<int>(std::ceil((r.controller.stop_slowdown_s + settle_s) / T));
  int k = 0;
  while (rg.cycle().controlword[0] == can::cia402::controlword::kEnableOperation && k < 1000) {
    EXPECT_EQ(rg.ctl().state(), RunState::kStopping);
    ++k;
  }
  EXPECT_EQ(k, slow);
  // The platform came to rest along its path: the circle's speed is still rising at 0.2 s (its
  // 1 s ramp), so it went on by at most v_max t_s / 2, v_max the circle's full speed.
  const double v_max = 2 * M_PI * 0.01 / 2.0;  // the default circle: 10 mm radius, 2 s
  EXPECT_LT((rg.sim->plant().state().pose - pose0).head<3>().norm(),
            v_max * r.controller.stop_slowdown_s / 2 + 1e-4);
  // 2. The quick stop of drives at rest: each ramps from (nearly) zero speed, holds while its
  // brake closes (brake_close_delay_s, in SYNC periods in lockstep), then reports switch on
  // disabled in the TPDO of the next SYNC.
  // The first quick stop RPDO takes effect at the next SYNC: the ramps start there.
  rg.cycle();
  const model::Vec6 L_at_qs = rg.sim->plant().truth().L;
  const int at_rest = static_cast<int>(std::ceil((T + r.plant.brake_close_delay_s) / T - 1e-9));
  const int bound = at_rest + 3;
  int q = 2;
  while (!rg.ctl().finished() && q < 2 * bound) {
    const CycleRecord& c = rg.cycle();
    for (std::uint16_t cw : c.controlword) ASSERT_EQ(cw, can::cia402::controlword::kQuickStop);
    ++q;
  }
  EXPECT_EQ(rg.ctl().state(), RunState::kStopped) << rg.ctl().error();
  EXPECT_LE(q, bound);
  EXPECT_GE(q, at_rest);
  // From the ramps' start on the legs move by much less than one encoder count, and are held.
  // They are still to within the velocity jitter of the 0.5 N force quantum: on the lightest
  // joint-space mass (6.8 kg at home, docs/plant.md) one quantum changes a leg's speed by
  // q T / m = 0.15 mm/s per period. From there a ramp at 0x6085 is v^2 / 2a < 1 nm long, and
  // where the ramps of the six legs ask more than 0x6072 gives in the heavy direction the
  // drives saturate for the ramps' few microseconds and the velocity constraint takes the error
  // back at one e-fold per contact substep h: a distance of about v h = 15 nm. Both well below
  // one count (0.1 um). (Measured: 6 nm, with and without the disturbance observer. Before the
  // ramp's end ended a substep, RK4's stages sampled the ramp's deceleration past its end and a
  // leg at rest moved 0.24 um, 2.4 counts: this bound fails that plant.)
  const plant::Truth t = rg.sim->plant().truth();
  EXPECT_LT((t.L - L_at_qs).cwiseAbs().maxCoeff(), r.drive.encoder_resolution_m);
  for (const plant::BrakeState b : t.brake) EXPECT_EQ(b, plant::BrakeState::kHolding);
  rg.sim->idle(1'000'000);
  for (int n = 1; n <= 6; ++n) {
    EXPECT_EQ(rg.sim->plant().drive(n).powerState(), State::kSwitchOnDisabled);
    EXPECT_EQ(rg.sim->plant().drive(n).nmtState(), can::NmtState::kPreOperational);
  }
}

TEST(Controller, AReactionDuringTheSlowdownStillEndsTheStop) {
  // The stop is asked for once. Node 4's TPDOs lost from 0.21 s, inside the slowdown (it lasts
  // stop_slowdown_s plus the settling time, > 0.1 s): the supervisor reacts after
  // missing_tpdo_cycles, the drives are quick stopped, and the stop then ends as any other
  // (drives disabled, NMT pre-operational), with the reaction kept in the verdict; it used to
  // stay reacting until a fault reset.
  config::RigConfig r = rig();
  Rig rg(r, "[[event]]\nat_s = 0.21\nkind = \"drop_tpdo\"\nnode = 4\nduration_s = 0.05\n",
         "slowdown");
  for (int k = 0; k < 100; ++k) rg.cycle();  // running to 0.2 s at 500 Hz
  ASSERT_EQ(rg.ctl().state(), RunState::kRunning);
  rg.ctl().requestStop();
  bool reacted = false;
  for (int k = 0; k < 2000 && !rg.ctl().finished(); ++k) {
    const CycleRecord& c = rg.cycle();
    reacted = reacted || c.faults != 0;
    EXPECT_NE(c.state, RunState::kReacting) << c.cycle;
  }
  EXPECT_TRUE(reacted);
  EXPECT_EQ(rg.ctl().state(), RunState::kStopped) << rg.ctl().error();
  EXPECT_EQ(rg.ctl().supervisor().verdict().cause, fault::kMissingTpdo);
}

TEST(Controller, FaultRecordHoldsTheLastCyclesUpToTheLatch) {
  config::RigConfig r = rig();
  r.supervisor.record_cycles = 50;
  Rig rg(r, "[[event]]\nat_s = 0.2\nkind = \"drop_tpdo\"\nnode = 1\nduration_s = 0.1\n", "rec");
  while (rg.ctl().state() != RunState::kReacting) ASSERT_LT(rg.cycle().cycle, 2000);
  const std::int64_t latched = rg.ctl().supervisor().verdict().latched_cycle;
  std::vector<control::FaultRecordEntry> rec(50);
  ASSERT_EQ(rg.ctl().supervisor().record(rec.data(), rec.size()), 50u);
  EXPECT_EQ(rec.back().cycle, latched);
  EXPECT_EQ(rec.front().cycle, latched - 49);
  EXPECT_TRUE(rec.back().faults & fault::kMissingTpdo);
  EXPECT_TRUE(rec[48].faults & fault::kMissingTpdo);  // two cycles (missing_tpdo_cycles = 2)
  EXPECT_FALSE(rec[47].faults & fault::kMissingTpdo);
}

}  // namespace
}  // namespace stewart::controller
