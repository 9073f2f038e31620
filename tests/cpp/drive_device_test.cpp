// One emulated drive as a CANopen device on the in-memory bus, with the test as the master:
// boot-up and heartbeat, NMT states, SDO reads, writes and every abort of the spec, PDO
// remapping honoured, the synchronous rule (RPDO of cycle k applied at SYNC k+1), the heartbeat
// consumer with each 0x6007 option, SYNC and RPDO timeouts (at their bound and not before),
// stroke limits, EMCY on every fault and the fault reset.
#include <gtest/gtest.h>

#include <optional>
#include <vector>

#include "pdo_setup.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {
namespace {

namespace cw = can::cia402::controlword;
using can::Frame;
using can::NmtCommand;
using can::NmtState;
using can::SdoKind;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::uint8_t kNode = 3;
constexpr std::int64_t kBrakeCloseNs = 20 * kMs;
// A stop on the quick stop ramp from standstill (the fixture's samples have velocity 0): the
// ramp takes 0, then one 0x1006 period (2 ms) confirms the standstill, then the brake closes.
constexpr std::int64_t kStopFromRestNs = 2 * kMs + kBrakeCloseNs;

class DriveOnBus : public ::testing::Test {
 protected:
  DriveOnBus()
      : master_(bus_.attach(256)), dev_(bus_.attach(256)), drive_(kNode, settings(), dev_) {}

  static DriveSettings settings() {
    DriveSettings s;
    s.sync_timeout_periods = 3;
    s.rpdo_timeout_periods = 3;
    s.brake_close_delay_ns = kBrakeCloseNs;
    return s;
  }

  /// Frames the master sent reach the drive.
  void deliver() {
    Frame f;
    while (dev_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      drive_.onFrame(f, now_);
  }
  /// Everything the drive sent since the last call.
  std::vector<Frame> received() {
    std::vector<Frame> out;
    Frame f;
    while (master_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame)
      out.push_back(f);
    return out;
  }
  void send(const can::Message& m) {
    master_.send(*can::encode(m));
    deliver();
  }
  void nmt(NmtCommand c, std::uint8_t node = kNode) { send(can::Nmt{c, node}); }

  can::Sdo sdo(can::Sdo req) {
    req.node = kNode;
    req.to_server = true;
    send(req);
    std::vector<Frame> sdo;
    for (const auto& f : received())
      if (f.id == 0x580u + kNode) sdo.push_back(f);
    EXPECT_EQ(sdo.size(), 1u) << "one SDO response per request";
    if (sdo.empty()) return {};
    const auto r = can::decodeSdo(sdo.back());
    EXPECT_TRUE(r);
    return r ? *r : can::Sdo{};
  }
  can::Sdo read(std::uint16_t i, std::uint8_t s) {
    return sdo({kNode, true, SdoKind::kUpload, i, s, 0, 0});
  }
  can::Sdo write(std::uint16_t i, std::uint8_t s, std::uint32_t v, std::uint8_t size) {
    return sdo({kNode, true, SdoKind::kDownload, i, s, v, size});
  }
  void expectAck(const can::Sdo& r) {
    EXPECT_EQ(r.kind, SdoKind::kDownloadAck) << std::hex << "abort 0x" << r.value;
  }
  void expectAbort(const can::Sdo& r, std::uint32_t code) {
    EXPECT_EQ(r.kind, SdoKind::kAbort);
    EXPECT_EQ(r.value, code) << std::hex << "got 0x" << r.value << ", want 0x" << code;
  }

  /// Inside the default software limits 0x607D (100 000 .. 4 900 000 increments).
  static constexpr Sample kInside{2'000'000, 0, 0};

  void sync(const Sample& s = kInside) {
    counter_ = static_cast<std::uint8_t>(counter_ % can::kSyncCounterMax + 1);
    send(can::Sync{counter_});
    drive_.onSync(counter_, now_, s);
  }
  void rpdo(std::uint16_t controlword, std::int16_t force = 0) {
    send(can::Rpdo1{kNode, controlword, force});
  }
  std::optional<can::Tpdo1> tpdo(const std::vector<Frame>& frames) {
    for (const auto& f : frames)
      if (const auto t = can::decodeTpdo1(f)) return *t;
    return std::nullopt;
  }
  /// The one EMCY the drive sent since the last call, which must carry `code`.
  can::Emcy oneEmcy(std::uint16_t code) {
    const auto e = emcys(received());
    EXPECT_EQ(e.size(), 1u);
    if (e.empty()) return {};
    EXPECT_EQ(e[0].error_code, code) << std::hex << "0x" << e[0].error_code;
    return e[0];
  }
  std::vector<can::Emcy> emcys(const std::vector<Frame>& frames) {
    std::vector<can::Emcy> out;
    for (const auto& f : frames)
      if (const auto e = can::decodeEmcy(f)) out.push_back(*e);
    return out;
  }
  /// Power-on, then the rig's PDOs by the CiA 301 procedure, as the master writes them
  /// (spec.md "Boot sequence"): RPDO1 controlword + target force and TPDO1 statusword +
  /// position, both synchronous; PDO2-4 invalid.
  void boot() {
    drive_.powerOn(now_);
    received();
    configurePdos();
  }
  void configurePdos() {
    for (const auto& w : test::rigPdoWrites(kNode))
      expectAck(write(w.index, w.sub, w.value, w.size));
    received();
  }
  /// Operational and enabled through the spec's sequence, with the master's heartbeat seen.
  void enable() {
    boot();
    startAndEnable();
  }
  void startAndEnable() {
    nmt(NmtCommand::kStart);
    send(can::Heartbeat{can::kMasterNode, NmtState::kOperational});
    for (std::uint16_t c : {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation}) {
      rpdo(c);
      sync();
    }
    ASSERT_EQ(drive_.powerState(), State::kOperationEnabled);
    received();
  }
  void advance(std::int64_t dt_ns) {
    now_ += dt_ns;
    drive_.poll(now_);
  }
  /// `n` cycles of 2 ms as the master runs them: SYNC, RPDO (enable operation) and, if
  /// `master_heartbeat`, the master's heartbeat.
  void cycles(int n, bool master_heartbeat) {
    for (int k = 0; k < n; ++k) {
      advance(2 * kMs);
      sync();
      rpdo(cw::kEnableOperation);
      if (master_heartbeat) send(can::Heartbeat{can::kMasterNode, NmtState::kOperational});
    }
  }

  can::MemoryBus bus_;
  can::MemoryEndpoint& master_;
  can::MemoryEndpoint& dev_;
  Drive drive_;
  std::int64_t now_ = 1'000 * kMs;
  std::uint8_t counter_ = 0;
};

TEST_F(DriveOnBus, BootUpThenHeartbeatAtTheProducerPeriod) {
  drive_.powerOn(now_);
  auto f = received();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].id, 0x700u + kNode);
  EXPECT_EQ(can::decodeHeartbeat(f[0])->state, NmtState::kBootUp);
  EXPECT_EQ(drive_.nmtState(), NmtState::kPreOperational);
  advance(100 * kMs - 1);  // 0x1017 = 100 ms by default: nothing before it
  EXPECT_TRUE(received().empty());
  advance(1);
  f = received();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(can::decodeHeartbeat(f[0])->state, NmtState::kPreOperational);
  EXPECT_EQ(drive_.nextDeadline(), now_ + 100 * kMs);
  expectAck(write(0x1017, 0, 20, 2));
  advance(20 * kMs);
  EXPECT_EQ(received().size(), 1u);
}

TEST_F(DriveOnBus, NmtStatesAndResets) {
  boot();
  nmt(NmtCommand::kStart, 0);  // 0 = all nodes
  EXPECT_EQ(drive_.nmtState(), NmtState::kOperational);
  nmt(NmtCommand::kStop, 5);  // another node
  EXPECT_EQ(drive_.nmtState(), NmtState::kOperational);
  nmt(NmtCommand::kStop);
  EXPECT_EQ(drive_.nmtState(), NmtState::kStopped);
  send(can::Sdo{kNode, true, SdoKind::kUpload, 0x1000, 0, 0, 0});
  EXPECT_TRUE(received().empty()) << "no SDO in stopped";
  nmt(NmtCommand::kEnterPreOperational);
  EXPECT_EQ(drive_.nmtState(), NmtState::kPreOperational);
  expectAck(write(0x1017, 0, 55, 2));
  expectAck(write(0x6072, 0, 2000, 2));
  nmt(NmtCommand::kResetCommunication);
  auto f = received();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(can::decodeHeartbeat(f[0])->state, NmtState::kBootUp);
  EXPECT_EQ(read(0x1017, 0).value, 100u) << "communication objects back to defaults";
  EXPECT_EQ(read(0x6072, 0).value, 2000u) << "application objects kept";
  nmt(NmtCommand::kResetNode);
  received();
  EXPECT_EQ(read(0x6072, 0).value, 3000u) << "reset node: every object back to its default";
}

TEST_F(DriveOnBus, SdoReadsWritesAndAborts) {
  boot();
  can::Sdo r = read(0x1000, 0);
  EXPECT_EQ(r.kind, SdoKind::kUploadReply);
  EXPECT_EQ(r.value, 0x00020192u);
  EXPECT_EQ(r.size, 4);
  EXPECT_EQ(read(0x1400, 1).value, 0x200u + kNode) << "$NODEID defaults";
  EXPECT_EQ(read(0x1800, 1).value, 0x180u + kNode);
  expectAck(write(0x1006, 0, 4000, 4));
  EXPECT_EQ(read(0x1006, 0).value, 4000u);
  EXPECT_EQ(drive_.cyclePeriodNs(), 4 * kMs);
  expectAck(write(0x607D, 1, static_cast<std::uint32_t>(-5), 4));
  EXPECT_EQ(drive_.od().getSigned(0x607D, 1), -5);
  expectAbort(write(0x1000, 0, 1, 4), can::sdo_abort::kReadOnly);
  expectAbort(write(0x6041, 0, 1, 2), can::sdo_abort::kReadOnly);
  expectAbort(read(0x2000, 0), can::sdo_abort::kNoObject);
  expectAbort(write(0x2000, 0, 1, 1), can::sdo_abort::kNoObject);
  expectAbort(read(0x1016, 5), can::sdo_abort::kNoSubindex);
  expectAbort(write(0x1017, 0, 50, 4), can::sdo_abort::kLengthTooHigh);  // u16 written as 4 B
  expectAbort(write(0x1006, 0, 50, 2), can::sdo_abort::kLengthTooLow);   // u32 written as 2 B
  expectAbort(write(0x6060, 0, 8, 1), can::sdo_abort::kValueRange);      // only CST (10)
  expectAbort(write(0x6007, 0, 7, 2), can::sdo_abort::kValueRange);
  expectAbort(write(0x6076, 0, 0, 4), can::sdo_abort::kValueRange);
  expectAbort(write(0x1019, 0, 1, 1), can::sdo_abort::kValueRange);
  expectAbort(write(0x1800, 2, 241, 1), can::sdo_abort::kValueRange);  // reserved
  expectAbort(write(0x1800, 2, 252, 1), can::sdo_abort::kValueRange);  // RTR-only: not here
  expectAck(write(0x6060, 0, 10, 1));
  EXPECT_EQ(read(0x6061, 0).value, 10u);
  // A segmented download initiate (0x21) is refused, naming the object.
  Frame seg;
  seg.id = 0x600 + kNode;
  seg.len = 8;
  seg.data = {0x21, 0x00, 0x10, 0x00, 8, 0, 0, 0};
  master_.send(seg);
  deliver();
  auto f = received();
  ASSERT_EQ(f.size(), 1u);
  const can::Sdo a = *can::decodeSdo(f[0]);
  EXPECT_EQ(a.kind, SdoKind::kAbort);
  EXPECT_EQ(a.index, 0x1000);
  EXPECT_EQ(a.value, can::sdo_abort::kBadCommand);
  // PDO records are not writable in operational.
  nmt(NmtCommand::kStart);
  expectAbort(write(0x1A00, 0, 0, 1), can::sdo_abort::kWrongState);
  expectAbort(write(0x1800, 1, 0x190, 4), can::sdo_abort::kWrongState);
  EXPECT_EQ(drive_.counters().sdo_aborts, 16u);
}

TEST_F(DriveOnBus, TpdoRemappingIsHonoured) {
  boot();
  // The CiA 301 procedure: the PDO invalid, sub 0 to 0, the entries, sub 0 to their number,
  // the PDO valid again.
  expectAck(write(0x1800, 1, 0x80000000u | (0x180 + kNode), 4));
  expectAbort(write(0x1A00, 1, 0x60640020, 4), can::sdo_abort::kValueRange);  // sub 0 != 0
  expectAck(write(0x1A00, 0, 0, 1));
  expectAck(write(0x1A00, 1, 0x60640020, 4));
  expectAck(write(0x1A00, 2, 0x60770010, 4));
  expectAbort(write(0x1A00, 3, 0x10000020, 4), can::sdo_abort::kCannotMap);  // not mappable
  expectAbort(write(0x1A00, 3, 0x60640010, 4), can::sdo_abort::kCannotMap);  // wrong length
  expectAck(write(0x1A00, 3, 0x606C0020, 4));
  expectAbort(write(0x1A00, 0, 3, 1), can::sdo_abort::kMappingTooLong);  // 10 bytes > 8
  expectAbort(write(0x1A00, 0, 5, 1), can::sdo_abort::kMappingTooLong);
  expectAck(write(0x1A00, 0, 2, 1));
  expectAck(write(0x1800, 1, 0x190, 4));  // another COB-ID, while invalid
  expectAck(write(0x1801, 2, 2, 1));      // TPDO2 every 2nd SYNC, then valid
  expectAck(write(0x1A01, 0, 0, 1));
  expectAck(write(0x1A01, 1, 0x606C0020, 4));
  expectAck(write(0x1A01, 2, 0x60770010, 4));
  expectAck(write(0x1A01, 0, 2, 1));
  expectAck(write(0x1801, 1, 0x283, 4));
  nmt(NmtCommand::kStart);
  Sample s{123456, -789, -42};
  std::vector<Frame> f;
  for (int k = 0; k < 4; ++k) {
    sync(s);
    const auto got = received();
    f.insert(f.end(), got.begin(), got.end());
  }
  int tpdo1 = 0, tpdo2 = 0;
  for (const auto& fr : f) {
    if (fr.id == 0x190) {
      ++tpdo1;
      ASSERT_EQ(fr.len, 6);  // position i32, then force actual i16
      EXPECT_EQ(fr.data[0] | fr.data[1] << 8 | fr.data[2] << 16 | fr.data[3] << 24, 123456);
      EXPECT_EQ(static_cast<std::int16_t>(fr.data[4] | fr.data[5] << 8), -42);
    }
    if (fr.id == 0x283) {
      ++tpdo2;
      const auto t = can::decodeTpdo2(fr);
      ASSERT_TRUE(t);
      EXPECT_EQ(t->velocity, -789);
      EXPECT_EQ(t->force, -42);
    }
    EXPECT_NE(fr.id, 0x180u + kNode) << "the old COB-ID is not used any more";
  }
  EXPECT_EQ(tpdo1, 4);
  EXPECT_EQ(tpdo2, 2);
}

TEST_F(DriveOnBus, RpdoMappingRefusesReadOnlyObjects) {
  boot();
  expectAck(write(0x1400, 1, 0x80000000u | (0x200 + kNode), 4));
  expectAck(write(0x1600, 0, 0, 1));
  expectAbort(write(0x1600, 1, 0x60410010, 4), can::sdo_abort::kCannotMap);
  expectAck(write(0x1600, 1, 0x60710010, 4));  // force first, then the controlword
  expectAck(write(0x1600, 2, 0x60400010, 4));
  expectAck(write(0x1600, 0, 2, 1));
  expectAck(write(0x1400, 1, 0x200 + kNode, 4));
  nmt(NmtCommand::kStart);
  Frame f;
  f.id = 0x200 + kNode;
  f.len = 4;
  f.data = {0xC8, 0x00, 0x06, 0x00};  // 200 per-mille, shutdown
  master_.send(f);
  deliver();
  sync();
  EXPECT_EQ(drive_.powerState(), State::kReadyToSwitchOn);
  EXPECT_EQ(drive_.od().getSigned(0x6071), 200);
}

TEST_F(DriveOnBus, EnableSequenceAndTheSynchronousRule) {
  boot();
  nmt(NmtCommand::kStart);
  rpdo(cw::kShutdown, 200);
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled) << "an RPDO waits for the next SYNC";
  sync({1'000'000, 0, 0});
  EXPECT_EQ(drive_.powerState(), State::kReadyToSwitchOn);
  auto t = tpdo(received());
  ASSERT_TRUE(t);
  EXPECT_EQ(can::cia402::stateOf(t->statusword), State::kReadyToSwitchOn);
  EXPECT_EQ(t->position, 1'000'000);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff) << "no force before enabled";
  rpdo(cw::kSwitchOn, 200);
  sync();
  received();
  rpdo(cw::kEnableOperation, 200);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  sync();
  t = tpdo(received());
  EXPECT_EQ(can::cia402::stateOf(t->statusword), State::kOperationEnabled);
  const ForceCommand c = drive_.force();
  EXPECT_EQ(c.mode, ForceCommand::Mode::kTarget);
  EXPECT_DOUBLE_EQ(c.target_N, 100.0);      // 200 per-mille of 500 N
  EXPECT_DOUBLE_EQ(c.max_force_N, 1500.0);  // 3000 per-mille of 500 N
  rpdo(cw::kEnableOperation, 32767);        // beyond 0x6072: limited
  sync();
  EXPECT_DOUBLE_EQ(drive_.force().target_N, 1500.0);
}

TEST_F(DriveOnBus, MasterHeartbeatLossQuickStopsAtTheConsumerTimeNotBefore) {
  enable();
  // 0x1016:1 = 127 << 16 | 200 ms by default; the last master heartbeat at now_, the SYNCs and
  // RPDOs go on.
  rpdo(cw::kEnableOperation);
  cycles(100, false);
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled) << "not before the consumer time";
  EXPECT_TRUE(emcys(received()).empty());
  advance(1);
  const can::Emcy e = oneEmcy(emcy::kHeartbeat);
  EXPECT_EQ(e.error_register & 0x11, 0x11);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);  // 0x6007 = 3 by default
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kStop);
  EXPECT_EQ(drive_.force().decel_inc_per_s2, 10'000'000u);  // 0x6085's power-on default
  advance(kStopFromRestNs - 1);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);
  advance(1);
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled);
  received();
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  EXPECT_EQ(drive_.counters().heartbeat_timeouts, 1u);
}

TEST_F(DriveOnBus, AbortConnectionOptionCodes) {
  // The state at the reaction, and after the stop on the quick stop ramp (0x605E = 0x605A = 2).
  struct Case {
    std::int16_t option;
    State at, after;
  };
  const Case cases[] = {{0, State::kOperationEnabled, State::kOperationEnabled},
                        {1, State::kFaultReactionActive, State::kFault},
                        {2, State::kSwitchOnDisabled, State::kSwitchOnDisabled},
                        {3, State::kQuickStopActive, State::kSwitchOnDisabled}};
  for (const auto& [option, expected, after] : cases) {
    boot();  // power-on: every object at its default
    expectAck(write(0x6007, 0, static_cast<std::uint16_t>(option), 2));
    startAndEnable();
    rpdo(cw::kEnableOperation);
    cycles(101, false);  // 202 ms without the master's heartbeat
    advance(0);
    EXPECT_EQ(drive_.powerState(), expected) << "0x6007 = " << option;
    cycles(static_cast<int>(kStopFromRestNs / (2 * kMs)), false);  // SYNCs go on
    EXPECT_EQ(drive_.powerState(), after) << "0x6007 = " << option;
    const auto e = emcys(received());
    ASSERT_GE(e.size(), 1u) << "0x6007 = " << option;
    EXPECT_EQ(e[0].error_code, emcy::kHeartbeat);
  }
}

TEST_F(DriveOnBus, SyncLossQuickStopsAfterTheSyncTimeoutNotBefore) {
  enable();
  sync();  // the last SYNC at now_
  rpdo(cw::kEnableOperation);
  received();
  // Timeout = 3 x 0x1006 (2 ms) = 6 ms. The master heartbeat keeps coming.
  for (int k = 0; k < 6; ++k) {
    advance(kMs);
    send(can::Heartbeat{can::kMasterNode, NmtState::kOperational});
  }
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
  EXPECT_TRUE(emcys(received()).empty());
  advance(1);
  const can::Emcy e = oneEmcy(emcy::kCommunication);
  EXPECT_EQ(e.vendor[0], emcy_reason::kSyncTimeout);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);
  EXPECT_EQ(drive_.counters().sync_timeouts, 1u);
}

TEST_F(DriveOnBus, RpdoLossQuickStopsAtTheThirdSyncWithoutOne) {
  enable();
  sync();
  sync();
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled) << "two SYNCs without RPDO: fine";
  EXPECT_TRUE(emcys(received()).empty());
  sync();
  oneEmcy(emcy::kRpdoTimeout);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);
}

TEST_F(DriveOnBus, StrokeLimitFaultsWithEmcyAndNeedsAnExplicitReset) {
  enable();
  rpdo(cw::kEnableOperation);
  sync({4'900'001, 0, 0});  // 0x607D:2 = 4 900 000 by default
  oneEmcy(emcy::kPositionLimit);
  EXPECT_EQ(drive_.powerState(), State::kFaultReactionActive);
  // 0x605E = 2: the fault reaction slows the leg down on the quick stop ramp and holds it while
  // the brake closes; only then is the power stage off (fault).
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kStop);
  const std::int64_t t0 = now_;
  for (int k = 1; k < kStopFromRestNs / (2 * kMs); ++k) {
    advance(2 * kMs);
    sync();
  }
  advance(t0 + kStopFromRestNs - 1 - now_);
  EXPECT_EQ(drive_.powerState(), State::kFaultReactionActive);
  advance(1);
  EXPECT_EQ(drive_.powerState(), State::kFault);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  rpdo(cw::kEnableOperation);
  sync();
  EXPECT_EQ(drive_.powerState(), State::kFault) << "no way out but a fault reset";
  rpdo(cw::kFaultReset);
  sync();
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled);
  const can::Emcy reset = oneEmcy(emcy::kReset);
  EXPECT_EQ(reset.error_register, 0);
}

TEST_F(DriveOnBus, QuickStopLastsTheRampFromTheSampledVelocityThenAPeriodThenTheBrake) {
  enable();
  rpdo(cw::kEnableOperation);
  // 0x606C = -100 000 increments/s (10 mm/s at 0.1 um) sampled at the SYNC the quick stop
  // takes effect at, 0x6085 = 10^7 increments/s^2 (its default): 10 ms of ramp.
  sync();
  rpdo(cw::kQuickStop);
  sync({2'000'000, -100'000, 0});
  ASSERT_EQ(drive_.powerState(), State::kQuickStopActive);
  const std::int64_t stop_ns = 10 * kMs + kStopFromRestNs;
  advance(stop_ns - 1);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kStop);
  advance(1);
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled);
}

TEST_F(DriveOnBus, QuickStopAndFaultReactionOptionCodes) {
  boot();
  // This drive implements 0 (disable drive function) and 2 (slow down on the quick stop ramp)
  // of CiA 402's option codes; the others it refuses, as it refuses a ramp of 0.
  for (const std::uint16_t index : {std::uint16_t{0x605A}, std::uint16_t{0x605E}}) {
    EXPECT_EQ(read(index, 0).value, 2u);
    for (const int v : {1, 3, 5, 6, 7, 8, 0xFFFF})
      expectAbort(write(index, 0, static_cast<std::uint32_t>(v), 2), can::sdo_abort::kValueRange);
  }
  expectAbort(write(0x6085, 0, 0, 4), can::sdo_abort::kValueTooLow);
  expectAck(write(0x6085, 0, 50'000'000, 4));
  // 0x605A = 0: a quick stop is a disable at once (the leg is left to its brake).
  expectAck(write(0x605A, 0, 0, 2));
  startAndEnable();
  rpdo(cw::kQuickStop);
  sync();
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  // 0x605E = 0: a fault switches the power stage off at the next poll, no ramp.
  expectAck(write(0x605E, 0, 0, 2));
  rpdo(cw::kShutdown);
  sync();
  rpdo(cw::kEnableOperation);
  sync();
  ASSERT_EQ(drive_.powerState(), State::kOperationEnabled);
  drive_.raiseFault(0x2310, now_);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  advance(0);
  EXPECT_EQ(drive_.powerState(), State::kFault);
}

TEST_F(DriveOnBus, RaisedFaultAndShortRpdo) {
  enable();
  Frame f;
  f.id = 0x200 + kNode;
  f.len = 3;  // the mapping needs 4 bytes
  master_.send(f);
  deliver();
  auto e = emcys(received());
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].error_code, emcy::kPdoLength);
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
  drive_.raiseFault(0x2310, now_);
  e = emcys(received());
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].error_code, 0x2310);
  EXPECT_EQ(e[0].error_register & 0x01, 0x01);
  EXPECT_EQ(read(0x603F, 0).value, 0x2310u);
}

TEST_F(DriveOnBus, SafeTorqueOffDisablesWithoutAFaultOrEmcyAndRefusesTheEnableSequence) {
  enable();
  drive_.setSafeTorqueOff(true);
  EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled);
  EXPECT_EQ(drive_.force().mode, ForceCommand::Mode::kOff);
  sync();
  const auto t = tpdo(received());
  ASSERT_TRUE(t);  // still operational: the statusword tells the master
  EXPECT_EQ(can::cia402::stateOf(t->statusword), State::kSwitchOnDisabled);
  EXPECT_EQ(t->statusword & 0x0010, 0) << "no voltage enabled";
  EXPECT_TRUE(emcys(received()).empty());
  EXPECT_EQ(read(0x603F, 0).value, 0u) << "no error code";
  for (std::uint16_t c : {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation}) {
    rpdo(c);
    sync();
    EXPECT_EQ(drive_.powerState(), State::kSwitchOnDisabled) << "refused while STO is on";
  }
  drive_.setSafeTorqueOff(false);
  for (std::uint16_t c : {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation}) {
    rpdo(c);
    sync();
  }
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
}

TEST_F(DriveOnBus, SyncWithoutItsCounterIsReported) {
  enable();
  drive_.onBadSync();
  oneEmcy(emcy::kSyncLength);
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
}

TEST_F(DriveOnBus, LeavingOperationalWhileEnabledIsAConnectionAbort) {
  enable();
  nmt(NmtCommand::kEnterPreOperational);
  const can::Emcy e = oneEmcy(emcy::kCommunication);
  EXPECT_EQ(e.vendor[0], emcy_reason::kNmtLeftOperational);
  EXPECT_EQ(drive_.powerState(), State::kQuickStopActive);
  sync();
  EXPECT_TRUE(received().empty()) << "no PDOs outside operational";
}

TEST_F(DriveOnBus, MutedHeartbeatAndDroppedTpdo) {
  enable();
  drive_.setHeartbeatMuted(true);
  drive_.setTpdoDropped(true);
  rpdo(cw::kEnableOperation);
  cycles(150, true);  // 300 ms: three heartbeat periods
  EXPECT_TRUE(received().empty());
  drive_.setHeartbeatMuted(false);
  drive_.setTpdoDropped(false);
  cycles(50, true);  // 100 ms: one heartbeat
  int tpdos = 0, heartbeats = 0;
  for (const auto& f : received()) {
    tpdos += f.id == 0x180u + kNode;
    heartbeats += f.id == 0x700u + kNode;
  }
  EXPECT_EQ(tpdos, 50);
  EXPECT_EQ(heartbeats, 1);
}

TEST_F(DriveOnBus, PowerOnDefaultsAreThePredefinedConnectionSetAndEventDriven) {
  drive_.powerOn(now_);
  received();
  for (std::uint16_t k = 0; k < kPdos; ++k) {
    EXPECT_EQ(read(0x1400 + k, 1).value, 0x200u + 0x100u * k + kNode);
    EXPECT_EQ(read(0x1800 + k, 1).value, 0x180u + 0x100u * k + kNode);
    EXPECT_EQ(read(0x1400 + k, 2).value, 255u);
    EXPECT_EQ(read(0x1800 + k, 2).value, 255u);
  }
  EXPECT_EQ(read(0x1A00, 0).value, 1u);
  EXPECT_EQ(read(0x1A00, 1).value, 0x60410010u);
  // Operational: every event-driven TPDO goes out once on entry, then again when its data
  // change (TPDO2 maps the position: the next SYNC's sample changes it), never at a SYNC as such.
  nmt(NmtCommand::kStart);
  auto f = received();
  ASSERT_EQ(f.size(), 4u);
  for (std::uint16_t k = 0; k < kPdos; ++k) EXPECT_EQ(f[k].id, 0x180u + 0x100u * k + kNode);
  EXPECT_EQ(f[0].len, 2) << "statusword only";
  sync(kInside);
  f = received();
  ASSERT_EQ(f.size(), 1u) << "only TPDO2 (statusword, position) changed";
  EXPECT_EQ(f[0].id, 0x280u + kNode);
  sync(kInside);
  EXPECT_TRUE(received().empty()) << "same data, no event";
  // RPDO1 (type 255) takes effect on receipt, not at the next SYNC; the statusword changes and
  // the TPDOs that map it follow at once.
  Frame r;
  r.id = 0x200 + kNode;
  r.len = 2;
  r.data = {0x06, 0x00};  // shutdown
  master_.send(r);
  deliver();
  EXPECT_EQ(drive_.powerState(), State::kReadyToSwitchOn);
  EXPECT_EQ(received().size(), 4u);
}

TEST_F(DriveOnBus, TheCia301PdoRulesAreEnforcedWithTheirAbortCodes) {
  drive_.powerOn(now_);
  received();
  const std::uint32_t rpdo1 = 0x200 + kNode, invalid = 0x80000000u;
  // The master's old sequence: the mapping's sub-index 0 while RPDO1 is valid. Refused.
  expectAck(write(0x1400, 1, rpdo1, 4));
  expectAbort(write(0x1600, 0, 0, 1), can::sdo_abort::kValueRange);
  expectAbort(write(0x1600, 1, 0x60710010, 4), can::sdo_abort::kValueRange);
  // A valid PDO's CAN-ID is not changed to another valid one; bit 31 may be set at any time.
  expectAbort(write(0x1400, 1, 0x210, 4), can::sdo_abort::kValueRange);
  expectAck(write(0x1400, 1, invalid | rpdo1, 4));
  // Entries only while sub-index 0 is 0.
  expectAbort(write(0x1600, 1, 0x60710010, 4), can::sdo_abort::kValueRange);
  expectAck(write(0x1600, 0, 0, 1));
  // Not valid with nothing mapped; never on a reserved CAN-ID.
  expectAbort(write(0x1400, 1, rpdo1, 4), can::sdo_abort::kValueRange);
  expectAck(write(0x1600, 1, 0x60400010, 4));
  expectAbort(write(0x1600, 2, 0x10000020, 4), can::sdo_abort::kCannotMap);  // not mappable
  expectAbort(write(0x1600, 2, 0x60410010, 4), can::sdo_abort::kCannotMap);  // read-only: no RPDO
  expectAbort(write(0x1600, 2, 0x60640048, 4), can::sdo_abort::kMappingTooLong);  // 72 bit
  expectAck(write(0x1600, 0, 1, 1));
  expectAbort(write(0x1400, 1, 0x701, 4), can::sdo_abort::kValueRange);  // heartbeat's ID
  expectAbort(write(0x1400, 1, 0x581, 4), can::sdo_abort::kValueRange);  // SDO's
  expectAbort(write(0x1400, 1, 0x20000000u | rpdo1, 4), can::sdo_abort::kValueRange);  // 29-bit
  expectAck(write(0x1400, 1, rpdo1, 4));
  // Over 64 bits or more than four entries: 0x06040042.
  expectAck(write(0x1800, 1, invalid | (0x180 + kNode), 4));
  expectAck(write(0x1A00, 0, 0, 1));
  expectAck(write(0x1A00, 1, 0x60640020, 4));
  expectAck(write(0x1A00, 2, 0x606C0020, 4));
  expectAck(write(0x1A00, 3, 0x60410010, 4));
  expectAbort(write(0x1A00, 0, 3, 1), can::sdo_abort::kMappingTooLong);
  expectAbort(write(0x1A00, 0, 5, 1), can::sdo_abort::kMappingTooLong);
  expectAck(write(0x1A00, 0, 2, 1));
  // The inhibit time only while invalid; transmission types 241..253 never.
  expectAck(write(0x1800, 3, 10, 2));
  expectAck(write(0x1800, 1, 0x180 + kNode, 4));
  expectAbort(write(0x1800, 3, 20, 2), can::sdo_abort::kValueRange);
  expectAbort(write(0x1800, 2, 253, 1), can::sdo_abort::kValueRange);
  expectAck(write(0x1800, 5, 50, 2));  // the event timer: at any time
  // Nothing of a PDO changes in operational.
  nmt(NmtCommand::kStart);
  received();
  expectAbort(write(0x1400, 1, invalid | rpdo1, 4), can::sdo_abort::kWrongState);
  expectAbort(write(0x1602, 0, 0, 1), can::sdo_abort::kWrongState);
  // A read-only object, an object that does not exist, wrong sizes.
  expectAbort(write(0x1800, 0, 5, 1), can::sdo_abort::kReadOnly);
  expectAbort(read(0x1804, 1), can::sdo_abort::kNoObject);
  expectAbort(read(0x1800, 4), can::sdo_abort::kNoSubindex);
  expectAbort(write(0x6040, 0, 6, 4), can::sdo_abort::kLengthTooHigh);
  expectAbort(write(0x6076, 0, 6, 1), can::sdo_abort::kLengthTooLow);
}

TEST_F(DriveOnBus, EventTimerAndInhibitTimeOfAnEventDrivenTpdo) {
  drive_.powerOn(now_);
  received();
  for (std::uint16_t k = 1; k < kPdos; ++k)
    expectAck(write(0x1800 + k, 1, 0x80000000u | (0x180u + 0x100u * k + kNode), 4));
  expectAck(write(0x1800, 1, 0x80000000u | (0x180 + kNode), 4));
  expectAck(write(0x1800, 3, 100, 2));  // inhibit 10 ms (100 us units)
  expectAck(write(0x1800, 5, 50, 2));   // event timer 50 ms
  expectAck(write(0x1800, 1, 0x180 + kNode, 4));
  nmt(NmtCommand::kStart);
  ASSERT_EQ(received().size(), 1u) << "once on entering operational";
  EXPECT_EQ(drive_.nextDeadline(), now_ + 50 * kMs) << "the event timer";
  advance(50 * kMs - 1);
  EXPECT_TRUE(received().empty());
  advance(1);
  EXPECT_EQ(received().size(), 1u) << "the event timer ran out: sent unchanged";
  // A change 1 ms later waits for the inhibit time (10 ms after the last transmission).
  advance(kMs);
  expectAck(write(0x6040, 0, 0x06, 2));  // shutdown: the statusword changes
  EXPECT_TRUE(received().empty()) << "within the inhibit time";
  EXPECT_EQ(drive_.nextDeadline(), now_ + 9 * kMs);
  advance(9 * kMs);
  auto f = received();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(can::cia402::stateOf(static_cast<std::uint16_t>(f[0].data[0] | f[0].data[1] << 8)),
            State::kReadyToSwitchOn);
}

TEST_F(DriveOnBus, ModesOfOperationMayBeWrittenWhileEnabledOnlyCstExists) {
  enable();
  // CiA 402 lets the master change 0x6060 in any state; this drive has cyclic synchronous
  // torque (10) only, so 10 is acknowledged (no change) and every other mode refused, in
  // operation enabled as in every other state.
  expectAck(write(0x6060, 0, 10, 1));
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
  expectAbort(write(0x6060, 0, 8, 1), can::sdo_abort::kValueRange);  // cyclic sync. position
  expectAbort(write(0x6060, 0, 1, 1), can::sdo_abort::kValueRange);  // profile position
  EXPECT_EQ(read(0x6061, 0).value, 10u);
  EXPECT_EQ(drive_.powerState(), State::kOperationEnabled);
}

}  // namespace
}  // namespace stewart::drive
