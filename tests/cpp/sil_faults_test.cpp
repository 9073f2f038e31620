// stewart-faultbridge's rule engine inside the SIL (sil::SilRig): without rules every frame
// crosses unchanged both ways; a dropped TPDO1 is missed in the cycles the rule's window covers
// and the supervisor reacts after missing_tpdo_cycles of them, as on the wire; a delayed one is
// waited for, as stewart-controller --clock lockstep waits, so the cycles are those of a run
// without the rule while simulated time stretches by the delays.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "stewart/controller/controller.hpp"
#include "stewart/sil/sil_rig.hpp"

namespace stewart::sil {
namespace {

using controller::CycleRecord;
using controller::RunState;
namespace fault = control::fault;

config::RigConfig rig() {
  return config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
}

config::FaultRules rules(const std::string& text, const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name + ".toml";
  std::ofstream(path) << text;
  return config::loadFaultRules(path);
}

/// A booted SIL at home holding, with `faults` between the controller and the plant; every
/// application's SYNC is recorded.
struct Sil {
  Sil(const config::RigConfig& r, const config::FaultRules& faults)
      : settings(controller::settingsFor(r)), nominal(r.nominal), hold(r.nominal.home) {
    sim = std::make_unique<SilRig>(
        r, config::Scenario{}, settings, nominal, hold, faults,
        [this](const faultbridge::Injection& in) { syncs.push_back(in.sync); });
    EXPECT_TRUE(sim->boot()) << sim->controller().error();
  }
  controller::Settings settings;
  model::Model nominal;
  control::HoldTrajectory hold;
  std::unique_ptr<SilRig> sim;
  std::vector<std::int64_t> syncs;
};

TEST(SilFaults, WithoutRulesEveryFrameCrossesTheBridgeUnchanged) {
  Sil s(rig(), config::FaultRules{});
  for (int k = 0; k < 200; ++k) ASSERT_EQ(s.sim->cycle().faults, 0) << k;
  const faultbridge::BridgeStats& st = s.sim->bridge().stats();
  EXPECT_GT(st.received[0], 200u);       // SYNCs, RPDOs, SDOs, NMT, the master's heartbeat
  EXPECT_GT(st.received[1], 6u * 200u);  // TPDO1s, boot-ups, SDO answers, heartbeats
  for (int side : {0, 1}) EXPECT_EQ(st.forwarded[side], st.received[side]) << side;
  EXPECT_EQ(st.syncs, 200);
  EXPECT_TRUE(s.syncs.empty());
}

TEST(SilFaults, ADroppedTpdoIsMissedInItsWindowAndReactedToAfterTheTolerance) {
  config::RigConfig r = rig();
  const int n = r.supervisor.missing_tpdo_cycles;
  ASSERT_GE(n, 2);
  {
    // One cycle fewer than the tolerance: bridged by the prediction, no reaction.
    Sil s(r, rules("[[rule]]\nname = \"n2\"\ndirection = \"to_controller\"\ncob_id = 0x182\n"
                   "from_sync = 60\nuntil_sync = " +
                       std::to_string(60 + n - 1) + "\naction = \"drop\"\n",
                   "drop-short"));
    int missing = 0;
    for (int k = 0; k < 200; ++k) {
      const CycleRecord& c = s.sim->cycle();
      ASSERT_NE(c.state, RunState::kReacting) << c.cycle;
      if (c.tpdo_missing & 0x02) {
        EXPECT_GE(c.cycle, 60) << "missed before the rule's window";
        ++missing;
      }
    }
    EXPECT_EQ(missing, n - 1);
    EXPECT_EQ(s.syncs.size(), static_cast<std::size_t>(n - 1));
  }
  {
    // Lost for good from SYNC 60: missing in n cycles in a row, the latch in the n-th.
    Sil s(r, rules("[[rule]]\nname = \"n2\"\ndirection = \"to_controller\"\ncob_id = 0x182\n"
                   "from_sync = 60\naction = \"drop\"\n",
                   "drop-long"));
    std::int64_t first = -1;
    for (int k = 0; k < 300 && !s.sim->controller().finished(); ++k) {
      const CycleRecord& c = s.sim->cycle();
      if (first < 0 && (c.tpdo_missing & 0x02)) first = c.cycle;
      if (c.state == RunState::kReacting) break;
    }
    ASSERT_EQ(s.syncs.front(), 60);
    EXPECT_EQ(first, 60);
    const auto& v = s.sim->controller().supervisor().verdict();
    EXPECT_EQ(v.cause, fault::kMissingTpdo);
    EXPECT_EQ(v.latched_cycle, first + n - 1);
  }
}

TEST(SilFaults, ADelayedTpdoIsWaitedForAsLockstepWaitsAndTheCyclesAreUnchanged) {
  const config::RigConfig r = rig();
  Sil plain(r, config::FaultRules{});
  // 3 ms: longer than the 2 ms period, far shorter than the lockstep wait.
  Sil late(r, rules("[[rule]]\nname = \"n1 late\"\ndirection = \"to_controller\"\n"
                    "cob_id = 0x181\nfrom_sync = 20\nuntil_sync = 120\naction = \"delay\"\n"
                    "delay_us = 3000\n",
                    "delay"));
  ASSERT_LT(3'000'000, controller::kLockstepWaitNs);
  const std::int64_t t0_plain = plain.sim->now(), t0_late = late.sim->now();
  for (int k = 0; k < 200; ++k) {
    const CycleRecord& a = plain.sim->cycle();
    const CycleRecord& b = late.sim->cycle();
    ASSERT_EQ(a.cycle, b.cycle);
    ASSERT_EQ(b.tpdo_missing, 0) << b.cycle;
    ASSERT_EQ(a.force_N, b.force_N) << b.cycle;  // the same law on the same lengths
    ASSERT_EQ(a.state, b.state) << b.cycle;
  }
  EXPECT_EQ(late.syncs.size(), 100u);
  // Each delayed cycle's law ran 3 ms after its SYNC instead of at once, and the next SYNC
  // follows the law by one period: 3 ms more per delayed cycle.
  EXPECT_EQ((late.sim->now() - t0_late) - (plain.sim->now() - t0_plain), 100 * 3'000'000);
}

}  // namespace
}  // namespace stewart::sil
