// The CANopen master: its SDO plan, the dispatch of received frames to each CiA 301 service
// (master_nmt.cpp, master_sdo.cpp, master_pdo.cpp) and the boot's phases (spec.md "Boot sequence
// (master)").
#include "stewart/master/master.hpp"

#include <cmath>
#include <cstdarg>
#include <cstdio>

#include "stewart/can/cia402.hpp"
#include "stewart/can/codec.hpp"

namespace stewart::master {
namespace {

constexpr std::uint32_t kInvalid = 0x80000000u;  ///< COB-ID bit 31: the PDO is not valid

}  // namespace

const char* toString(Phase p) {
  switch (p) {
    case Phase::kIdle: return "idle";
    case Phase::kWaitBootUp: return "waiting for boot-up";
    case Phase::kConfigure: return "configuring";
    case Phase::kStarted: return "started";
    case Phase::kFailed: return "failed";
  }
  return "?";
}

const char* toString(SdoOutcome::Status s) {
  switch (s) {
    case SdoOutcome::Status::kPending: return "pending";
    case SdoOutcome::Status::kVerified: return "verified";
    case SdoOutcome::Status::kAbsent: return "absent";
    case SdoOutcome::Status::kRefused: return "refused";
    case SdoOutcome::Status::kMismatch: return "mismatch";
  }
  return "?";
}

Master::Master(const MasterConfig& config, can::Transport& tx) : cfg_(config), tx_(tx) {
  for (int i = 0; i < kDrives; ++i) {
    const auto n = static_cast<std::uint32_t>(i + 1);
    const SdoItem items[] = {
        {0x6060, 0, 10, 1},  // cyclic synchronous torque (force)
        {0x1006, 0, cfg_.period_us, 4},
        {0x1017, 0, cfg_.drive_heartbeat_ms, 2},
        {0x1016, 1, (std::uint32_t{can::kMasterNode} << 16) | cfg_.consumer_time_ms, 4},
        {0x6007, 0, static_cast<std::uint16_t>(cfg_.abort_option), 2},
        // A quick stop and a fault reaction slow down on the quick stop ramp and hold while the
        // brake closes (CiA 402 option code 2 for both), at the rig's deceleration.
        {0x605A, 0, 2, 2},
        {0x605E, 0, 2, 2},
        {0x6085, 0, cfg_.quick_stop_deceleration, 4},
        {0x6076, 0, cfg_.rated_force_mN, 4},
        {0x6072, 0, cfg_.max_force_per_mille, 2},
        {0x607D, 1, static_cast<std::uint32_t>(cfg_.limit_min[static_cast<std::size_t>(i)]), 4},
        {0x607D, 2, static_cast<std::uint32_t>(cfg_.limit_max[static_cast<std::size_t>(i)]), 4},
        // The PDOs by the CiA 301 procedure: the PDO invalid (COB-ID bit 31), its transmission
        // type, the mapping's sub-index 0 to 0, the entries, sub-index 0 to their number, then
        // the COB-ID without bit 31. A drive refuses mapping writes to a valid PDO (0x06090030).
        // RPDO1: controlword, target force; synchronous (every SYNC).
        {0x1400, 1, kInvalid | (0x200 + n), 4},
        {0x1400, 2, 1, 1},
        {0x1600, 0, 0, 1},
        {0x1600, 1, 0x60400010, 4},
        {0x1600, 2, 0x60710010, 4},
        {0x1600, 0, 2, 1},
        {0x1400, 1, 0x200 + n, 4},
        // RPDO2-4 of the predefined connection set, which drives ship valid: made invalid.
        {0x1401, 1, kInvalid | (0x300 + n), 4, true},
        {0x1402, 1, kInvalid | (0x400 + n), 4, true},
        {0x1403, 1, kInvalid | (0x500 + n), 4, true},
        // TPDO1: statusword, position actual; synchronous (every SYNC).
        {0x1800, 1, kInvalid | (0x180 + n), 4},
        {0x1800, 2, 1, 1},
        {0x1A00, 0, 0, 1},
        {0x1A00, 1, 0x60410010, 4},
        {0x1A00, 2, 0x60640020, 4},
        {0x1A00, 0, 2, 1},
        {0x1800, 1, 0x180 + n, 4},
        // TPDO2-4: invalid (TPDO2 is for CAN FD or a low rate, spec.md).
        {0x1801, 1, kInvalid | (0x280 + n), 4, true},
        {0x1802, 1, kInvalid | (0x380 + n), 4, true},
        {0x1803, 1, kInvalid | (0x480 + n), 4, true},
    };
    static_assert(std::size(items) <= kPlanMax);
    plan_count_ = 0;
    for (const SdoItem& it : items)
      plan_[static_cast<std::size_t>(i)][static_cast<std::size_t>(plan_count_++)] = it;
  }
}

const SdoItem* Master::plan(int node, int& count) const {
  count = plan_count_;
  return plan_[static_cast<std::size_t>(node - 1)].data();
}

void Master::send(const can::Frame& f) {
  const can::SendStatus st = tx_.send(f);
  if (st == can::SendStatus::kOk) return;
  ++counters_.send_failures;
  if (st == can::SendStatus::kBufferFull) ++counters_.tx_refused;
  if (st == can::SendStatus::kNetworkDown) ++counters_.tx_net_down;
}

void Master::fail(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(error_, sizeof error_, fmt, ap);
  va_end(ap);
  phase_ = Phase::kFailed;
}

namespace {

/// `id` is the COB-ID `base` + node of one of the six drives.
bool ofDrive(std::uint32_t id, std::uint32_t base) {
  return id > base && id <= base + kDrives;
}

/// One of the identifiers the rig's protocol uses (SYNC, EMCY, TPDO1, SDO answer, heartbeat of
/// nodes 1..6), whatever the frame's format.
bool rigId(std::uint32_t id) {
  return id == can::cob::kSync || ofDrive(id, can::cob::kEmcy) || ofDrive(id, can::cob::kTpdo1) ||
         ofDrive(id, can::cob::kSdoResponse) || ofDrive(id, can::cob::kHeartbeat);
}

}  // namespace

std::optional<can::Tpdo1> Master::onFrame(const can::Frame& f, std::int64_t now_ns) {
  if (f.error) return std::nullopt;
  const std::uint32_t id = f.id;
  if (f.extended || f.rtr || f.fd) {
    // Nothing the drives send looks like this; with a rig identifier it is counted (a third
    // node, a misconfigured drive), otherwise it is somebody else's traffic.
    if (rigId(id)) ++counters_.malformed_frames;
    return std::nullopt;
  }
  // Each CiA 301 service's frames to its handler (master_pdo.cpp, master_nmt.cpp,
  // master_sdo.cpp); a frame of the rig's identifiers that does not decode is counted.
  bool decoded = true;
  std::optional<can::Tpdo1> tpdo;
  if (id == can::cob::kSync) {
    // This master is the SYNC producer and does not receive its own frames: any SYNC on the
    // bus is another producer's.
    ++counters_.foreign_syncs;
  } else if (ofDrive(id, can::cob::kTpdo1)) {
    tpdo = onTpdo1(f);
    decoded = tpdo.has_value();
  } else if (ofDrive(id, can::cob::kEmcy)) {
    decoded = onEmcy(f);
  } else if (ofDrive(id, can::cob::kHeartbeat)) {
    decoded = onHeartbeat(f, now_ns);
  } else if (ofDrive(id, can::cob::kSdoResponse)) {
    decoded = onSdoFrame(f, now_ns);
  }
  if (!decoded) ++counters_.malformed_frames;
  return tpdo;
}

void Master::poll(std::int64_t now_ns) {
  switch (phase_) {
    case Phase::kWaitBootUp: return pollBoot(now_ns);
    case Phase::kConfigure: return pollConfigure(now_ns);
    case Phase::kStarted: return pollStarted(now_ns);
    default: break;
  }
}

BudgetCheck checkBusBudget(const can::BusLoadInput& in, double ceiling) {
  BudgetCheck c;
  c.load = can::busLoad(in);
  c.ok = c.load.load <= ceiling;
  c.message = can::describe(in, c.load);
  if (!c.ok) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  ": over the ceiling of %.1f %% (bus.budget_ceiling_percent); the highest rate "
                  "under it is %.1f Hz",
                  100.0 * ceiling, c.load.maxRateHz(ceiling));
    c.message += buf;
  }
  return c;
}

std::uint16_t enableStep(std::uint16_t statusword) {
  namespace cw = can::cia402::controlword;
  using can::cia402::State;
  switch (can::cia402::stateOf(statusword)) {
    case State::kSwitchOnDisabled: return cw::kShutdown;
    case State::kReadyToSwitchOn: return cw::kSwitchOn;
    case State::kSwitchedOn:
    case State::kOperationEnabled: return cw::kEnableOperation;
    case State::kFault: return cw::kFaultReset;
    case State::kQuickStopActive:
    case State::kFaultReactionActive:
    case State::kNotReadyToSwitchOn: return cw::kDisableVoltage;
  }
  return cw::kDisableVoltage;
}

}  // namespace stewart::master
