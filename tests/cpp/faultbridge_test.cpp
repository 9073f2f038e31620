// stewart-faultbridge's core between two in-memory buses (the controller's, the plant's): it
// forwards everything unchanged without rules, each action does what docs/fault-bridge.md says
// inside its SYNC window and nowhere else, seeded randomness repeats, injections keep their rate,
// the modelled bus arbitrates and takes each frame's bit time (a babbling idiot starves it), and
// a broken rules file is refused with its line and key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/faultbridge/bridge.hpp"

namespace stewart::faultbridge {
namespace {

using can::Frame;

config::FaultRules rulesFrom(const std::string& text, const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name + ".toml";
  std::ofstream(path) << text;
  return config::loadFaultRules(path);
}

Frame frame(std::uint32_t id, std::initializer_list<std::uint8_t> data) {
  Frame f;
  f.id = id;
  f.len = static_cast<std::uint8_t>(data.size());
  std::size_t i = 0;
  for (auto b : data) f.data[i++] = b;
  return f;
}

/// controller node -- bus A -- bridge -- bus B -- plant node.
class Rig {
 public:
  explicit Rig(const config::FaultRules& rules)
      : ctrl_(a_.attach(4096, true)),
        side_a_(a_.attach(4096, true)),
        side_b_(b_.attach(4096, true)),
        plant_(b_.attach(4096, true)),
        bridge_(rules, side_a_, side_b_, [this](const Injection& in) { log.push_back(in); }) {}
  void fromController(const Frame& f) {
    ctrl_.send(f);
    pump();
  }
  void fromPlant(const Frame& f) {
    plant_.send(f);
    pump();
  }
  void sync() { fromController(frame(0x080, {})); }
  void advance(std::int64_t dt_ns) {
    now += dt_ns;
    bridge_.poll(now);
  }
  std::vector<Frame> atPlant() { return drain(plant_); }
  std::vector<Frame> atController() { return drain(ctrl_); }
  Bridge& bridge() { return bridge_; }
  std::vector<Injection> log;
  std::int64_t now = 1'000'000'000;

 private:
  void pump() {
    Frame f;
    while (side_a_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      bridge_.onFrame(Side::kController, f, now);
    while (side_b_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      bridge_.onFrame(Side::kPlant, f, now);
  }
  static std::vector<Frame> drain(can::MemoryEndpoint& ep) {
    std::vector<Frame> out;
    Frame f;
    while (ep.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      out.push_back(f);
    return out;
  }
  can::MemoryBus a_, b_;
  can::MemoryEndpoint &ctrl_, &side_a_, &side_b_, &plant_;
  Bridge bridge_;
};

TEST(FaultBridge, WithoutRulesEveryFrameCrossesUnchangedBothWays) {
  Rig rg(config::FaultRules{});
  rg.sync();
  rg.fromController(frame(0x201, {0x0F, 0, 0x10, 0x20}));
  rg.fromPlant(frame(0x181, {0x27, 0x06, 1, 2, 3, 4}));
  Frame fd = frame(0x281, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12});
  fd.fd = fd.brs = true;
  rg.fromPlant(fd);
  const auto p = rg.atPlant();
  const auto c = rg.atController();
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], frame(0x080, {}));
  EXPECT_EQ(p[1], frame(0x201, {0x0F, 0, 0x10, 0x20}));
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0], frame(0x181, {0x27, 0x06, 1, 2, 3, 4}));
  EXPECT_EQ(c[1], fd);
  EXPECT_EQ(rg.bridge().stats().syncs, 1);
  EXPECT_TRUE(rg.log.empty());
}

TEST(FaultBridge, DropActsOnItsIdDirectionAndSyncWindowOnly) {
  Rig rg(rulesFrom(
      "[[rule]]\nname = \"node 2 TPDO1 lost\"\ndirection = \"to_controller\"\ncob_id = 0x182\n"
      "from_sync = 2\nuntil_sync = 4\naction = \"drop\"\n",
      "drop"));
  int got = 0;
  for (int k = 1; k <= 5; ++k) {
    rg.sync();  // SYNC k
    rg.fromPlant(frame(0x181, {0x27, 0}));
    rg.fromPlant(frame(0x182, {0x27, 0}));
    rg.fromController(frame(0x182, {0}));  // the other direction: never matched
    for (const Frame& f : rg.atController()) got += f.id == 0x182;
    EXPECT_EQ(rg.atPlant().size(), 2u) << "SYNC and the frame to the plant, cycle " << k;
  }
  EXPECT_EQ(got, 3) << "SYNCs 2 and 3 lose node 2's TPDO1";
  ASSERT_EQ(rg.log.size(), 2u);
  EXPECT_EQ(rg.log[0].sync, 2);
  EXPECT_EQ(rg.log[1].sync, 3);
  EXPECT_EQ(rg.bridge().stats().applied[0], 2u);
}

TEST(FaultBridge, DelayHoldsAFrameBackByItsTime) {
  Rig rg(
      rulesFrom("[[rule]]\ndirection = \"to_controller\"\ncob_ids = [0x181, 0x186]\n"
                "action = \"delay\"\ndelay_us = 3000\n",
                "delay"));
  rg.fromPlant(frame(0x183, {1}));
  EXPECT_TRUE(rg.atController().empty());
  EXPECT_EQ(rg.bridge().nextDeadline(), rg.now + 3'000'000);
  rg.advance(2'999'999);
  EXPECT_TRUE(rg.atController().empty());
  rg.advance(1);
  EXPECT_EQ(rg.atController().size(), 1u);
}

TEST(FaultBridge, DuplicateHoldCorruptTruncateAndFlags) {
  Rig rg(rulesFrom(
      "[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x181\naction = \"duplicate\"\n"
      "[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x182\naction = \"hold\"\nfrom_sync = 1\n"
      "[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x183\naction = \"corrupt\"\n"
      "bytes = [2, 5]\nxor = [0x80, 0x01]\n"
      "[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x184\naction = \"truncate\"\ndlc = 3\n"
      "[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"flags\"\nflags = \"rtr\"\n",
      "actions"));
  rg.fromPlant(frame(0x182, {1}));  // before SYNC 1: the hold rule is not active: forwarded
  rg.sync();
  rg.fromPlant(frame(0x181, {9}));
  rg.fromPlant(frame(0x182, {2}));  // stale: the last one (1) again
  rg.fromPlant(frame(0x183, {0, 1, 2, 3, 4, 5}));
  rg.fromPlant(frame(0x184, {0, 1, 2, 3, 4, 5}));
  rg.fromController(frame(0x201, {0x0F, 0, 0, 0}));
  const auto c = rg.atController();
  ASSERT_EQ(c.size(), 6u);
  EXPECT_EQ(c[0], frame(0x182, {1}));
  EXPECT_EQ(c[1], frame(0x181, {9}));
  EXPECT_EQ(c[2], frame(0x181, {9}));
  EXPECT_EQ(c[3], frame(0x182, {1})) << "held: a stale copy";
  EXPECT_EQ(c[4], frame(0x183, {0, 1, 2 ^ 0x80, 3, 4, 5 ^ 0x01}));
  EXPECT_EQ(c[5], frame(0x184, {0, 1, 2}));
  const auto p = rg.atPlant();
  ASSERT_EQ(p.size(), 2u);
  EXPECT_TRUE(p[1].rtr);
  EXPECT_EQ(rg.log.size(), 5u);
}

TEST(FaultBridge, DriftAddsAGrowingOffsetToAPositionThenKeepsIt) {
  // 0x6064 of node 2's TPDO1 (bytes 2..5) drifts by -3 counts per SYNC from SYNC 2 for 3 SYNCs,
  // then stays 9 counts off until SYNC 7, where the window closes and the true value is back.
  Rig rg(
      rulesFrom("[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x182\naction = \"drift\"\n"
                "byte = 2\ncounts_per_sync = -3\nramp_syncs = 3\nfrom_sync = 2\n"
                "until_sync = 7\n",
                "drift"));
  const std::int32_t truth = 1;  // near zero: the offsets cross it, as a counter's wrap would
  std::vector<std::int32_t> seen;
  for (int k = 1; k <= 8; ++k) {
    rg.sync();  // SYNC k
    rg.fromPlant(*can::encode(can::Tpdo1{2, 0x0627, truth}));
    rg.fromPlant(frame(0x182, {0x27, 0x06, 1}));  // too short for the field: forwarded as it is
    const auto c = rg.atController();
    ASSERT_EQ(c.size(), 2u);
    const auto got = can::decodeTpdo1(c[0]);
    ASSERT_TRUE(got.ok());
    EXPECT_EQ(got->statusword, 0x0627) << "only the field changes";
    seen.push_back(got->position);
    EXPECT_EQ(c[1], frame(0x182, {0x27, 0x06, 1}));
  }
  EXPECT_EQ(seen, (std::vector<std::int32_t>{1, -2, -5, -8, -8, -8, 1, 1}));
  EXPECT_EQ(rg.bridge().stats().applied[0], 5u) << "SYNCs 2..6, the short frames not";
}

TEST(FaultBridge, InjectionKeepsItsRateInsideItsWindow) {
  Rig rg(
      rulesFrom("[[rule]]\nname = \"babbling idiot\"\ndirection = \"to_plant\"\n"
                "action = \"inject\"\nid = 0x001\ndata = [0xFF]\nrate_hz = 1000\n"
                "from_sync = 1\nuntil_sync = 2\n",
                "inject"));
  rg.advance(10'000'000);
  EXPECT_TRUE(rg.atPlant().empty()) << "not before SYNC 1";
  rg.sync();
  (void)rg.atPlant();
  for (int k = 0; k < 100; ++k) rg.advance(1'000'000);  // 100 ms at 1 kHz
  const auto p = rg.atPlant();
  EXPECT_GE(p.size(), 100u);
  EXPECT_LE(p.size(), 101u);
  EXPECT_EQ(p[0], frame(0x001, {0xFF}));
  rg.sync();  // SYNC 2 closes the window
  (void)rg.atPlant();
  for (int k = 0; k < 10; ++k) rg.advance(1'000'000);
  for (const Frame& f : rg.atPlant()) EXPECT_NE(f.id, 0x001u);
}

TEST(FaultBridge, ReorderSwapsAFrameWithTheNextOneOrSendsItAtItsLatest) {
  Rig rg(
      rulesFrom("[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x182\naction = \"reorder\"\n"
                "max_hold_us = 5000\n",
                "reorder"));
  rg.fromPlant(frame(0x182, {1}));
  EXPECT_TRUE(rg.atController().empty()) << "held back";
  EXPECT_EQ(rg.bridge().nextDeadline(), rg.now + 5'000'000);
  rg.fromPlant(frame(0x183, {2}));
  const auto c = rg.atController();
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0], frame(0x183, {2}));
  EXPECT_EQ(c[1], frame(0x182, {1})) << "after the next frame";
  rg.fromPlant(frame(0x182, {3}));  // nothing follows: out at max_hold_us
  rg.advance(4'999'999);
  EXPECT_TRUE(rg.atController().empty());
  rg.advance(1);
  EXPECT_EQ(rg.atController(), std::vector<Frame>{frame(0x182, {3})});
  rg.fromController(frame(0x182, {4}));  // the other direction: not matched
  EXPECT_EQ(rg.atPlant().size(), 1u);
  EXPECT_EQ(rg.log.size(), 2u);
}

TEST(FaultBridge, AnInjectedErrorFrameCarriesItsClassBits) {
  Rig rg(
      rulesFrom("[[rule]]\ndirection = \"to_controller\"\naction = \"inject\"\nerror = true\n"
                "id = 0x40\ndata = []\nrate_hz = 1\n",
                "errinject"));
  rg.advance(1);
  const auto c = rg.atController();
  ASSERT_EQ(c.size(), 1u);
  EXPECT_TRUE(c[0].error);
  EXPECT_EQ(c[0].id, 0x40u);  // CAN_ERR_BUSOFF
  EXPECT_EQ(c[0].len, 0);
}

TEST(FaultBridge, SeededProbabilityRepeatsAndHasItsRate) {
  auto pattern = [](std::uint64_t seed) {
    Rig rg(rulesFrom("seed = " + std::to_string(seed) +
                         "\n[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x181\n"
                         "action = \"drop\"\nprobability = 0.25\n",
                     "p" + std::to_string(seed)));
    std::string s;
    for (int k = 0; k < 4000; ++k) {
      rg.fromPlant(frame(0x181, {1}));
      s += rg.atController().empty() ? 'x' : '.';
    }
    return s;
  };
  const std::string a = pattern(7), b = pattern(7), c = pattern(8);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // 4000 Bernoulli(0.25) draws: 1000 expected, sigma = sqrt(4000 * 0.25 * 0.75) = 27.4; 5 sigma.
  const auto drops = std::count(a.begin(), a.end(), 'x');
  EXPECT_NEAR(static_cast<double>(drops), 1000.0, 5 * 27.4);
}

TEST(FaultBridge, TheModelledBusTakesEachFramesBitTimeAndArbitratesByIdentifier) {
  Rig rg(rulesFrom("bus_bitrate_bps = 1000000\n", "bus"));
  // 55 + 10 n bits at 1 Mbit/s: a 6-byte TPDO1 115 us, an 8-byte frame 135 us, a SYNC 55 us.
  rg.fromPlant(frame(0x183, {1, 2, 3, 4, 5, 6}));
  EXPECT_TRUE(rg.atController().empty()) << "on the bus for 115 us";
  rg.advance(114'999);
  EXPECT_TRUE(rg.atController().empty());
  rg.advance(1);
  ASSERT_EQ(rg.atController().size(), 1u);
  // While 0x183 is on the bus, 0x200 and then 0x080 begin to wait: 0x080 wins the next
  // arbitration though it came later; both directions share the one bus.
  rg.fromPlant(frame(0x183, {1, 2, 3, 4, 5, 6}));
  rg.advance(10'000);
  rg.fromController(frame(0x203, {0, 0, 0, 0, 0, 0, 0, 0}));
  rg.advance(10'000);
  rg.sync();
  rg.advance(95'000);  // 0x183 ends at 115 us
  EXPECT_EQ(rg.atController().size(), 1u);
  EXPECT_TRUE(rg.atPlant().empty());
  rg.advance(55'000);  // the SYNC: 55 us
  auto p = rg.atPlant();
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].id, 0x080u);
  rg.advance(134'999);
  EXPECT_TRUE(rg.atPlant().empty());
  rg.advance(1);  // 0x203: 135 us after the SYNC
  p = rg.atPlant();
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].id, 0x203u);
  EXPECT_EQ(rg.bridge().stats().bus_frames, 4u);
  EXPECT_EQ(rg.bridge().stats().bus_busy_ns, 115'000 + 115'000 + 55'000 + 135'000);
  EXPECT_EQ(rg.bridge().stats().bus_wait_max_ns, 160'000) << "0x203: from 10 us to 170 us";
}

TEST(FaultBridge, AFullRateBabblerOnTheModelledBusLetsNothingButNmtThrough) {
  Rig rg(
      rulesFrom("bus_bitrate_bps = 1000000\n[[rule]]\nname = \"babbler\"\n"
                "direction = \"to_controller\"\naction = \"inject\"\nid = 0x001\n"
                "data = [0]\nfull_rate = true\nfrom_sync = 1\nuntil_sync = 2\n",
                "babbler"));
  rg.sync();  // SYNC 1 opens the window: the babbler wins the arbitration against it
  rg.fromPlant(frame(0x181, {1, 2, 3, 4, 5, 6}));
  rg.fromController(frame(0x000, {0x01, 0x00}));     // NMT start: the one identifier below 0x001
  for (int k = 0; k < 100; ++k) rg.advance(10'000);  // 1 ms
  const auto c = rg.atController();
  const auto p = rg.atPlant();
  // The first babbler frame (65 us), then NMT (75 us), then babbler frames back to back.
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].id, 0x000u);
  EXPECT_EQ(c.size(), (1'000'000 - 75'000) / 65'000);
  for (const Frame& f : c) EXPECT_EQ(f.id, 0x001u);
  EXPECT_EQ(rg.log.size(), 1u) << "one injection published per window";
  EXPECT_EQ(rg.bridge().stats().applied[0], c.size()) << "counted as they are carried";
  rg.sync();  // SYNC 2 closes the window; it waits behind the babbler's last frame and SYNC 1
  (void)rg.atController();
  for (int k = 0; k < 100; ++k) rg.advance(10'000);
  const auto after = rg.atPlant();
  ASSERT_EQ(after.size(), 2u) << "the two SYNCs waited";
  EXPECT_EQ(after[0].id, 0x080u);
  EXPECT_EQ(after[1].id, 0x080u);
  const auto back = rg.atController();  // the babbler's frame that was on the bus, the TPDO
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].id, 0x001u);
  EXPECT_EQ(back[1].id, 0x181u) << "then the TPDO, after the SYNCs (higher identifier)";
}

TEST(FaultBridge, ABridgeBehindItsBusStillReadsTheSyncThatClosesTheWindow) {
  // The bridge did not run for 100 ms with a babbler's window open (a stalled guest): the
  // modelled bus owes 1538 frames of 65 us. One call carries at most 16 of them, so the bridge
  // reads its inputs again within 16 frames of work, and the SYNC that closes the window ends
  // the babbling there, however far behind the model is; then the SYNCs that waited go out.
  Rig rg(
      rulesFrom("bus_bitrate_bps = 1000000\n[[rule]]\nname = \"babbler\"\n"
                "direction = \"to_controller\"\naction = \"inject\"\nid = 0x001\n"
                "data = [0]\nfull_rate = true\nfrom_sync = 1\nuntil_sync = 2\n",
                "behind"));
  rg.sync();
  rg.advance(100'000'000);
  EXPECT_LE(rg.atController().size(), 16u) << "one call's frames";
  rg.advance(0);
  EXPECT_LE(rg.atController().size(), 16u);
  rg.sync();  // SYNC 2: the window closes at the next arbitration
  for (int k = 0; k < 10; ++k) rg.advance(100'000);  // 1 ms: the SYNCs' bit times pass
  const auto after = rg.atController();
  ASSERT_LE(after.size(), 1u) << "at most the babbler's frame that was on the bus";
  const auto p = rg.atPlant();
  ASSERT_EQ(p.size(), 2u) << "the two SYNCs, behind the babbler";
  EXPECT_EQ(p[0].id, 0x080u);
  EXPECT_EQ(p[1].id, 0x080u);
  EXPECT_LE(rg.bridge().stats().applied[0], 33u);
}

TEST(FaultBridge, ABrokenRulesFileIsRefusedWithItsLineAndKey) {
  const std::pair<std::string, std::string> cases[] = {
      {"[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"explode\"\n", "action"},
      {"[[rule]]\ndirection = \"to_plant\"\naction = \"drop\"\n", "cob_id"},
      {"[[rule]]\ndirection = \"both\"\naction = \"inject\"\nid = 1\ndata = [0]\nrate_hz = 10\n",
       "direction"},
      {"[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"corrupt\"\nbytes = [1]\n"
       "xor = [1, 2]\n",
       "xor"},
      {"[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"drop\"\nfrom_sync = 5\n"
       "until_sync = 5\n",
       "until_sync"},
      {"[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"drop\"\nprobabilty = 0.5\n",
       "probabilty"},
      {"[[rule]]\ndirection = \"to_plant\"\naction = \"inject\"\nerror = \"yes\"\nid = 0x40\n"
       "data = []\nrate_hz = 1\n",
       "error"},
      {"[[rule]]\ndirection = \"to_plant\"\ncob_id = 0x201\naction = \"reorder\"\nmax_hold_us = "
       "0\n",
       "max_hold_us"},
      {"[[rule]]\ndirection = \"to_plant\"\naction = \"inject\"\nid = 1\ndata = [0]\n"
       "full_rate = true\n",
       "full_rate"},  // no modelled bus
      {"bus_bitrate_bps = 1000000\n[[rule]]\ndirection = \"to_plant\"\naction = \"inject\"\n"
       "id = 1\ndata = [0]\nfull_rate = true\nrate_hz = 10\n",
       "rate_hz"},
      {"bus_bitrate_bps = 5\n", "bus_bitrate_bps"},
      {"[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x182\naction = \"drift\"\nbyte = 2\n"
       "counts_per_sync = 0\n",
       "counts_per_sync"},
      {"[[rule]]\ndirection = \"to_controller\"\ncob_id = 0x182\naction = \"drift\"\nbyte = 61\n"
       "counts_per_sync = 5\n",
       "byte"},
      {"bus_data_bitrate_bps = 2000000\n", "bus_data_bitrate_bps"},
  };
  int k = 0;
  for (const auto& [text, key] : cases) {
    try {
      rulesFrom(text, "bad" + std::to_string(k++));
      ADD_FAILURE() << "accepted: " << text;
    } catch (const config::ConfigError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(".toml:"), std::string::npos) << m;
      EXPECT_NE(m.find(key), std::string::npos) << m;
    }
  }
}

}  // namespace
}  // namespace stewart::faultbridge
