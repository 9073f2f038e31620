// The CANopen master core against the plant's emulated drives on the in-memory bus (a test may
// link both; firmware itself never links plant_sim): boot, SDO configuration verified by
// read-back, NMT start, the enable sequence over RPDO1, the SYNC counter, a missing drive, a
// read-back mismatch refused with node, object and both values, a lost drive heartbeat, and the
// anomalies the master counts. The drives power on with the predefined connection set (PDO1-4
// valid, event-driven), so the PDO configuration must follow the CiA 301 procedure or they
// refuse it.
#include "stewart/master/master.hpp"

#include <gtest/gtest.h>

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::master {
namespace {

constexpr std::int64_t kMs = 1'000'000;

MasterConfig config() {
  MasterConfig c;
  for (std::size_t i = 0; i < kDrives; ++i) {
    c.limit_min[i] = 100000;
    c.limit_max[i] = 4900000;
  }
  c.rated_force_mN = 400000;  // not the drive's default: the read-back must show the write
  c.max_force_per_mille = 3500;
  return c;
}

/// Master and drives on one in-memory bus; the test moves the frames and the clock.
class Bus : public ::testing::Test {
 protected:
  explicit Bus(int drives = 6)
      : master_ep_(bus_.attach(1024)), drive_ep_(bus_.attach(1024)), master_(config(), master_ep_) {
    for (int n = 1; n <= drives; ++n)
      drives_.push_back(std::make_unique<drive::Drive>(static_cast<std::uint8_t>(n),
                                                       drive::DriveSettings{}, drive_ep_));
    for (auto& d : drives_) d->powerOn(now_);
  }
  void pump() {
    can::Frame f;
    bool moved = true;
    while (moved) {
      moved = false;
      while (drive_ep_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
        moved = true;
        to_drives_.push_back(f);
        for (auto& d : drives_) d->onFrame(f, now_);
      }
      while (master_ep_.receive(f, std::chrono::nanoseconds::zero()) ==
             can::ReceiveStatus::kFrame) {
        moved = true;
        if (rewrite_) rewrite_(f);
        to_master_.push_back(f);
        if (const auto t = master_.onFrame(f, now_)) {
          tpdo_[t->node - 1u] = *t;
          tpdo_in_ |= 1u << (t->node - 1u);
        }
      }
    }
  }
  void step(std::int64_t dt_ns = kMs) {
    now_ += dt_ns;
    for (auto& d : drives_) d->poll(now_);
    master_.poll(now_);
    pump();
  }
  void bootToStarted() {
    master_.startBoot(now_);
    pump();
    for (int k = 0;
         k < 1000 && master_.phase() != Phase::kStarted && master_.phase() != Phase::kFailed; ++k)
      step();
    ASSERT_EQ(master_.phase(), Phase::kStarted) << master_.error();
  }
  /// One 2 ms cycle: SYNC, the drives sample and answer, RPDOs from enableStep().
  void cycle(bool enable = true) {
    step(2 * kMs);
    master_.sendSync();
    tpdo_in_ = 0;
    pump();
    for (auto& d : drives_) d->onSync(master_.syncCounter(), now_, drive::Sample{2'000'000, 0, 0});
    pump();
    std::array<std::uint16_t, kDrives> cw{};
    for (int n = 1; n <= kDrives; ++n)
      cw[static_cast<std::size_t>(n - 1)] = enable ? enableStep(tpdo(n).statusword) : 0;
    master_.sendRpdos(cw, {});
    pump();
  }

  /// Node n's last TPDO1 as the master handed it on (onFrame).
  const can::Tpdo1& tpdo(int n) const { return tpdo_[static_cast<std::size_t>(n - 1)]; }

  can::MemoryBus bus_;
  can::MemoryEndpoint& master_ep_;
  can::MemoryEndpoint& drive_ep_;
  Master master_;
  std::vector<std::unique_ptr<drive::Drive>> drives_;
  std::function<void(can::Frame&)> rewrite_;       ///< edits frames on their way to the master
  std::vector<can::Frame> to_drives_, to_master_;  ///< every frame on the bus, by direction
  std::array<can::Tpdo1, kDrives> tpdo_{};
  unsigned tpdo_in_ = 0;  ///< bit n-1: node n's TPDO1 handed on since the last SYNC
  std::int64_t now_ = 5'000 * kMs;
};

TEST_F(Bus, BootsConfiguresVerifiesAndStartsTheSixDrives) {
  bootToStarted();
  for (auto& d : drives_) {
    EXPECT_EQ(d->nmtState(), can::NmtState::kOperational);
    EXPECT_EQ(d->od().get(0x6076), 400000u);
    EXPECT_EQ(d->od().get(0x6072), 3500u);
    EXPECT_EQ(d->od().get(0x1006), 2000u);
    EXPECT_EQ(d->od().get(0x1016, 1), 0x007F00C8u);
    EXPECT_EQ(d->od().get(0x1400, 1), 0x200u + d->node());
  }
  int count = 0;
  const SdoItem* items = master_.plan(1, count);
  // Every item written and read back on each drive, and recorded so (--configure-only's lines).
  EXPECT_EQ(master_.counters().sdo_requests, static_cast<std::uint64_t>(2 * count * kDrives));
  for (int n = 1; n <= kDrives; ++n)
    for (int k = 0; k < count; ++k) {
      const SdoOutcome& o = master_.outcome(n, k);
      EXPECT_EQ(o.status, SdoOutcome::Status::kVerified) << "node " << n << " row " << k + 1;
      if (n == 1) {
        EXPECT_EQ(o.read_back, items[k].value) << "row " << k + 1;
      }
    }
}

TEST_F(Bus, EnableSequenceOverRpdoAndTheSyncCounter) {
  bootToStarted();
  for (int k = 0; k < 5; ++k) cycle();
  for (int n = 1; n <= kDrives; ++n) {
    EXPECT_EQ(can::cia402::stateOf(tpdo(n).statusword), can::cia402::State::kOperationEnabled)
        << "node " << n;
    EXPECT_EQ(tpdo(n).position, 2'000'000);
    EXPECT_TRUE(master_.drive(n).operational_seen) << "node " << n;
  }
  EXPECT_EQ(tpdo_in_, 0x3Fu) << "every drive's TPDO1 of the cycle handed on";
  const std::uint64_t tpdos = master_.counters().tpdos;
  for (int k = 0; k < 240; ++k) cycle();
  EXPECT_EQ(master_.syncCounter(), 5) << "245 SYNCs: the counter wrapped from 240 to 1";
  EXPECT_EQ(master_.counters().tpdos, tpdos + 240u * kDrives) << "one TPDO1 per drive and SYNC";
  // The drives consumed the master's heartbeat all along: no connection abort.
  for (auto& d : drives_) EXPECT_EQ(d->counters().heartbeat_timeouts, 0u);
}

class FiveDrives : public Bus {
 protected:
  FiveDrives() : Bus(5) {}
};

TEST_F(FiveDrives, AMissingDriveFailsTheBootAndIsNamed) {
  master_.startBoot(now_);
  pump();
  for (int k = 0; k < 3100; ++k) step();
  ASSERT_EQ(master_.phase(), Phase::kFailed);
  EXPECT_NE(std::string(master_.error()).find("node(s) 6"), std::string::npos) << master_.error();
}

TEST_F(Bus, AReadBackThatDisagreesIsRefusedWithNodeObjectAndBothValues) {
  // Node 4 acknowledges the write of 0x6076 but reads back its own rating, as a real drive with
  // a fixed rated force would: the master must refuse it.
  rewrite_ = [](can::Frame& f) {
    if (f.id == 0x584 && f.data[0] == 0x43 && f.data[1] == 0x76 && f.data[2] == 0x60) {
      const std::uint32_t own = 500000;
      for (int b = 0; b < 4; ++b)
        f.data[static_cast<std::size_t>(4 + b)] = static_cast<std::uint8_t>(own >> (8 * b));
    }
  };
  master_.startBoot(now_);
  pump();
  for (int k = 0; k < 1000 && master_.phase() != Phase::kFailed; ++k) step();
  ASSERT_EQ(master_.phase(), Phase::kFailed);
  const std::string e = master_.error();
  EXPECT_NE(e.find("node 4"), std::string::npos) << e;
  EXPECT_NE(e.find("0x6076:0"), std::string::npos) << e;
  EXPECT_NE(e.find("read back 500000"), std::string::npos) << e;
  EXPECT_NE(e.find("wrote 400000"), std::string::npos) << e;
  EXPECT_EQ(drives_[3]->nmtState(), can::NmtState::kPreOperational) << "never started";
  const SdoOutcome& o = master_.outcome(4, 8);  // row 9: 0x6076
  EXPECT_EQ(o.status, SdoOutcome::Status::kMismatch);
  EXPECT_EQ(o.read_back, 500000u);
  EXPECT_EQ(master_.outcome(4, 9).status, SdoOutcome::Status::kPending) << "not reached";
}

/// The master's SDO downloads to `node`, in the order they went on the bus.
std::vector<can::Sdo> downloads(const std::vector<can::Frame>& frames, int node) {
  std::vector<can::Sdo> out;
  for (const auto& f : frames)
    if (f.id == 0x600u + static_cast<unsigned>(node))
      if (const auto q = can::decodeSdo(f); q && q->kind == can::SdoKind::kDownload)
        out.push_back(*q);
  return out;
}

TEST_F(Bus, PdosAreConfiguredByTheCia301ProcedureAgainstDrivesWithTheirPowerOnDefaults) {
  // Power-on: the predefined connection set, valid and event-driven (what a real drive ships).
  for (auto& d : drives_) {
    for (std::uint16_t k = 0; k < 4; ++k) {
      EXPECT_EQ(d->od().get(0x1400 + k, 1), 0x200u + 0x100u * k + d->node());
      EXPECT_EQ(d->od().get(0x1800 + k, 1), 0x180u + 0x100u * k + d->node());
      EXPECT_EQ(d->od().get(0x1400 + k, 2), 255u);
      EXPECT_EQ(d->od().get(0x1800 + k, 2), 255u);
    }
    EXPECT_EQ(d->od().get(0x1A00, 0), 1u) << "TPDO1 maps the statusword alone";
  }
  bootToStarted();
  for (int n = 1; n <= kDrives; ++n) {
    const auto& d = *drives_[static_cast<std::size_t>(n - 1)];
    EXPECT_EQ(d.od().get(0x1400, 1), 0x200u + n);
    EXPECT_EQ(d.od().get(0x1800, 1), 0x180u + n);
    EXPECT_EQ(d.od().get(0x1400, 2), 1u);
    EXPECT_EQ(d.od().get(0x1800, 2), 1u);
    EXPECT_EQ(d.od().get(0x1600, 0), 2u);
    EXPECT_EQ(d.od().get(0x1A00, 2), 0x60640020u);
    for (std::uint16_t k = 1; k < 4; ++k) {
      EXPECT_NE(d.od().get(0x1400 + k, 1) & 0x80000000u, 0u) << "RPDO" << k + 1 << " invalid";
      EXPECT_NE(d.od().get(0x1800 + k, 1) & 0x80000000u, 0u) << "TPDO" << k + 1 << " invalid";
    }
    // On the bus: each mapping record is written only between its PDO's COB-ID with bit 31
    // (before) and without it (after), and its entries only while sub-index 0 is 0.
    bool valid[2] = {true, true};  // RPDO1, TPDO1 as they power on
    std::uint32_t count[2] = {1, 1};
    bool made_valid[2] = {false, false};
    for (const can::Sdo& q : downloads(to_drives_, n)) {
      const int which = q.index == 0x1400 || q.index == 0x1600   ? 0
                        : q.index == 0x1800 || q.index == 0x1A00 ? 1
                                                                 : -1;
      if (which < 0) continue;
      const auto w = static_cast<std::size_t>(which);
      if (q.index == 0x1400 || q.index == 0x1800) {
        if (q.subindex == 1) {
          valid[w] = (q.value & 0x80000000u) == 0;
          made_valid[w] = made_valid[w] || (valid[w] && count[w] == 2);
        }
        continue;
      }
      EXPECT_FALSE(valid[w]) << "node " << n << ": 0x" << std::hex << q.index << ":"
                             << int{q.subindex} << " written while the PDO is valid";
      if (q.subindex == 0)
        count[w] = q.value;
      else
        EXPECT_EQ(count[w], 0u) << "node " << n << ": an entry written while sub 0 != 0";
    }
    EXPECT_TRUE(made_valid[0] && made_valid[1]) << "node " << n << ": RPDO1/TPDO1 made valid";
  }
  EXPECT_EQ(master_.counters().sdo_absent, 0u);
  // Cycles: one synchronous TPDO1 per drive and SYNC, none of the event-driven PDO2-4.
  to_master_.clear();
  for (int k = 0; k < 20; ++k) cycle();
  int tpdo1 = 0;
  for (const auto& f : to_master_) {
    if (f.id > 0x180 && f.id <= 0x186) ++tpdo1;
    EXPECT_FALSE(f.id > 0x280 && f.id < 0x500) << "a PDO2-4 frame 0x" << std::hex << f.id;
  }
  EXPECT_EQ(tpdo1, 20 * kDrives);
}

TEST_F(Bus, APdoTheDriveDoesNotHaveIsSkippedAnyOtherAbortStopsTheBootNamingIt) {
  // Node 2 has no RPDO4 and no TPDO4 (it answers 0x06020000): fine, nothing to make invalid.
  rewrite_ = [](can::Frame& f) {
    if (f.id == 0x582 && f.data[0] == 0x60 && f.data[3] == 1 && f.data[2] == 0x14 &&
        (f.data[1] == 0x03)) {
      f.data = {0x80, 0x03, 0x14, 0x01, 0x00, 0x00, 0x02, 0x06};
    }
    if (f.id == 0x582 && f.data[0] == 0x60 && f.data[3] == 1 && f.data[2] == 0x18 &&
        (f.data[1] == 0x03)) {
      f.data = {0x80, 0x03, 0x18, 0x01, 0x00, 0x00, 0x02, 0x06};
    }
  };
  bootToStarted();
  EXPECT_EQ(master_.counters().sdo_absent, 2u);
  EXPECT_EQ(master_.outcome(2, 21).status, SdoOutcome::Status::kAbsent);  // row 22: 0x1403:1
  EXPECT_EQ(master_.outcome(2, 21).abort_code, 0x06020000u);
  EXPECT_EQ(master_.outcome(2, 31).status, SdoOutcome::Status::kAbsent);  // row 32: 0x1803:1
}

TEST_F(Bus, ARefusedPdoWriteStopsTheBootWithNodeObjectValueAndAbortCode) {
  // Node 5 refuses to make RPDO2 invalid with 0x06090030: not "absent", so the boot fails.
  rewrite_ = [](can::Frame& f) {
    if (f.id == 0x585 && f.data[0] == 0x60 && f.data[1] == 0x01 && f.data[2] == 0x14)
      f.data = {0x80, 0x01, 0x14, 0x01, 0x30, 0x00, 0x09, 0x06};
  };
  master_.startBoot(now_);
  pump();
  for (int k = 0; k < 1000 && master_.phase() != Phase::kFailed; ++k) step();
  ASSERT_EQ(master_.phase(), Phase::kFailed);
  const std::string e = master_.error();
  for (const char* want : {"node 5", "0x1401:1", "0x80000305", "0x06090030", "invalid value"})
    EXPECT_NE(e.find(want), std::string::npos) << want << " in: " << e;
  EXPECT_EQ(master_.outcome(5, 19).status, SdoOutcome::Status::kRefused);  // row 20: 0x1401:1
  EXPECT_EQ(master_.outcome(5, 19).abort_code, 0x06090030u);
}

TEST_F(Bus, ALostDriveHeartbeatIsSeenAfterTheConsumerTimeNotBefore) {
  bootToStarted();
  cycle();
  drives_[2]->setHeartbeatMuted(true);
  const std::int64_t muted_at = now_;
  // The last heartbeat of node 3 came at most 100 ms (0x1017) before muted_at.
  while (now_ - muted_at < 150 * kMs) {
    cycle();
    EXPECT_FALSE(master_.drive(3).heartbeat_lost) << (now_ - muted_at) / kMs << " ms";
  }
  while (now_ - muted_at < 360 * kMs) cycle();
  EXPECT_TRUE(master_.drive(3).heartbeat_lost);
  EXPECT_FALSE(master_.drive(2).heartbeat_lost);
}

// What a third node on the bus can do to the master: every anomaly is counted, and the ones
// that are faults are flagged for the supervisor (a second TPDO1 in a cycle, a late one:
// tpdo_intake_test).
TEST_F(Bus, ForeignSyncsMalformedFramesAndAnUnexpectedNmtStateAreCounted) {
  bootToStarted();
  for (int k = 0; k < 3; ++k) cycle();
  // A SYNC on the bus is another producer's: this master never receives its own.
  master_.onFrame(*can::encode(can::Sync{7}), now_);
  EXPECT_EQ(master_.counters().foreign_syncs, 1u);
  cycle();
  EXPECT_EQ(master_.counters().foreign_syncs, 1u) << "the master's own SYNC is not counted";
  // The rig's identifiers as a remote frame, a 29-bit frame, a 3-byte TPDO1, an empty
  // heartbeat: four malformed frames, none taken as data.
  can::Frame f = *can::encode(can::Tpdo1{1, 0x0637, 42});
  can::Frame rtr = f, ext = f, short_f = f, hb{};
  rtr.rtr = true;
  rtr.len = 0;
  ext.extended = true;
  short_f.len = 3;
  hb.id = 0x701;
  hb.len = 0;
  for (const can::Frame& g : {rtr, ext, short_f, hb})
    EXPECT_FALSE(master_.onFrame(g, now_).has_value()) << "not handed on as a TPDO1";
  EXPECT_EQ(master_.counters().malformed_frames, 4u);
  EXPECT_EQ(master_.onFrame(f, now_), (can::Tpdo1{1, 0x0637, 42})) << "the well-formed one is";
  // Another node's traffic on other identifiers is not ours to count.
  can::Frame other{};
  other.id = 0x321;
  other.len = 2;
  master_.onFrame(other, now_);
  EXPECT_EQ(master_.counters().malformed_frames, 4u);
  // A boot-up from a started drive: it reset and lost its configuration.
  EXPECT_FALSE(master_.drive(3).nmt_lost);
  master_.onFrame(*can::encode(can::Heartbeat{3, can::NmtState::kBootUp}), now_);
  EXPECT_TRUE(master_.drive(3).nmt_lost);
  // A pre-operational heartbeat from a drive that had been operational: its PDOs stopped.
  master_.onFrame(*can::encode(can::Heartbeat{4, can::NmtState::kPreOperational}), now_);
  EXPECT_TRUE(master_.drive(4).nmt_lost);
  EXPECT_EQ(master_.counters().unexpected_nmt, 2u);
  // Latched: an operational heartbeat afterwards does not bring the configuration back.
  master_.onFrame(*can::encode(can::Heartbeat{3, can::NmtState::kOperational}), now_);
  EXPECT_TRUE(master_.drive(3).nmt_lost);
}

TEST_F(Bus, APreOperationalHeartbeatSentBeforeTheNmtStartIsNotALoss) {
  bootToStarted();
  // Started, but node 5 has not been seen operational yet: its heartbeat may have left before
  // it took the NMT start (the frames crossed on the bus).
  master_.onFrame(*can::encode(can::Heartbeat{5, can::NmtState::kPreOperational}), now_);
  EXPECT_FALSE(master_.drive(5).nmt_lost);
  EXPECT_EQ(master_.counters().unexpected_nmt, 0u);
}

/// A transport whose sends return a chosen status (a full TX queue, an interface down).
struct RefusingTransport final : can::Transport {
  can::SendStatus status = can::SendStatus::kOk;
  can::SendStatus send(const can::Frame&) override { return status; }
  can::ReceiveStatus receive(can::Frame&, std::chrono::nanoseconds) override {
    return can::ReceiveStatus::kTimeout;
  }
  can::TransportStats stats() const override { return {}; }
};

TEST(Master, RefusedSendsAreCountedByWhy) {
  RefusingTransport tx;
  Master m(config(), tx);
  m.sendSync();
  EXPECT_EQ(m.counters().send_failures, 0u);
  tx.status = can::SendStatus::kBufferFull;
  m.sendSync();
  m.sendSync();
  tx.status = can::SendStatus::kNetworkDown;
  m.sendSync();
  EXPECT_EQ(m.counters().send_failures, 3u);
  EXPECT_EQ(m.counters().tx_refused, 2u);
  EXPECT_EQ(m.counters().tx_net_down, 1u);
}

TEST(BusBudget, TheDefaultCycleFitsAKilohertzOnClassicCanIsRefusedWithTheNumbers) {
  can::BusLoadInput in;  // 6 drives, 500 Hz, classic 1 Mbit/s, heartbeats every 100 ms
  BudgetCheck c = checkBusBudget(in, 0.70);
  EXPECT_TRUE(c.ok) << c.message;
  EXPECT_NEAR(100.0 * c.load.load, 66.7, 0.05);  // spec.md: 1325 bit per cycle + heartbeats
  in.rate_hz = 1000.0;
  c = checkBusBudget(in, 0.70);
  EXPECT_FALSE(c.ok);
  EXPECT_NE(c.message.find("133.0 %"), std::string::npos) << c.message;
  EXPECT_NE(c.message.find("ceiling of 70.0 %"), std::string::npos) << c.message;
  // (0.70 - 0.455 % of heartbeats) / 1325 us per cycle = 524.9 Hz.
  EXPECT_NE(c.message.find("highest rate under it is 524.9 Hz"), std::string::npos) << c.message;
  in.fd = true;
  in.data_bps = 5e6;
  EXPECT_TRUE(checkBusBudget(in, 0.70).ok) << "1 kHz needs CAN FD at 5 Mbit/s";
}

}  // namespace
}  // namespace stewart::master
