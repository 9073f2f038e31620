// The CANopen master's boot and cycle bookkeeping (spec.md "Boot sequence (master)").
#include "stewart/master/master.hpp"

#include <cmath>
#include <cstdarg>
#include <cstdio>

#include "stewart/can/cia402.hpp"
#include "stewart/can/codec.hpp"

namespace stewart::master {
namespace {

constexpr std::int64_t kMs = 1'000'000;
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

void Master::sendNmt(can::NmtCommand c) {
  send(*can::encode(can::Nmt{c, 0}));
}

void Master::startBoot(std::int64_t now_ns) {
  for (auto& d : drives_) d = DriveView{};
  step_.fill(0);
  for (auto& node : outcome_) node.fill(SdoOutcome{});
  error_[0] = '\0';
  phase_ = Phase::kWaitBootUp;
  boot_deadline_ns_ = now_ns + cfg_.boot_timeout_ns;
  sendNmt(can::NmtCommand::kResetCommunication);
}

void Master::sendSdo(int i, std::int64_t now_ns) {
  const SdoItem& it = plan_[static_cast<std::size_t>(i)]
                           [static_cast<std::size_t>(step_[static_cast<std::size_t>(i)] / 2)];
  can::Sdo q;
  q.node = static_cast<std::uint8_t>(i + 1);
  q.to_server = true;
  q.index = it.index;
  q.subindex = it.sub;
  if (step_[static_cast<std::size_t>(i)] % 2 == 0) {
    q.kind = can::SdoKind::kDownload;
    q.value = it.value;
    q.size = it.size;
  } else {
    q.kind = can::SdoKind::kUpload;
  }
  send(*can::encode(q));
  ++counters_.sdo_requests;
  sdo_deadline_[static_cast<std::size_t>(i)] = now_ns + cfg_.sdo_timeout_ns;
}

void Master::onSdo(int i, const can::Sdo& r, std::int64_t now_ns) {
  const auto k = static_cast<std::size_t>(i);
  if (phase_ != Phase::kConfigure || step_[k] >= 2 * plan_count_) return;
  const SdoItem& it = plan_[k][static_cast<std::size_t>(step_[k] / 2)];
  if (r.index != it.index || r.subindex != it.sub) return;  // not the answer to ours
  const bool writing = step_[k] % 2 == 0;
  SdoOutcome& out = outcome_[k][static_cast<std::size_t>(step_[k] / 2)];
  if (r.kind == can::SdoKind::kAbort) {
    out.abort_code = r.value;
    out.status = SdoOutcome::Status::kRefused;
  }
  if (r.kind == can::SdoKind::kAbort && writing && it.may_be_absent &&
      r.value == can::sdo_abort::kNoObject) {
    out.status = SdoOutcome::Status::kAbsent;
    step_[k] += 2;  // the drive has no such PDO: nothing to make invalid, nothing to read back
    ++counters_.sdo_absent;
    return next(i, now_ns);
  }
  if (r.kind == can::SdoKind::kAbort) {
    if (writing) {
      return fail("node %d: writing %u (0x%X) to 0x%04X:%u refused with SDO abort 0x%08X (%s)",
                  i + 1, it.value, it.value, it.index, it.sub, r.value, can::sdoAbortText(r.value));
    }
    return fail("node %d: reading back 0x%04X:%u refused with SDO abort 0x%08X (%s)", i + 1,
                it.index, it.sub, r.value, can::sdoAbortText(r.value));
  }
  if (writing && r.kind != can::SdoKind::kDownloadAck) {
    out.status = SdoOutcome::Status::kRefused;
    return fail("node %d: 0x%04X:%u: no download acknowledgement", i + 1, it.index, it.sub);
  }
  if (!writing) {
    const std::uint32_t mask = it.size >= 4 ? 0xFFFFFFFFu : (1u << (8 * it.size)) - 1u;
    out.read_back = r.value;
    out.status = r.kind == can::SdoKind::kUploadReply && (r.value & mask) == (it.value & mask)
                     ? SdoOutcome::Status::kVerified
                     : SdoOutcome::Status::kMismatch;
    if (out.status == SdoOutcome::Status::kMismatch) {
      return fail("node %d: 0x%04X:%u read back %u (0x%X), the master wrote %u (0x%X)", i + 1,
                  it.index, it.sub, r.value, r.value, it.value, it.value);
    }
  }
  ++step_[k];
  next(i, now_ns);
}

void Master::next(int i, std::int64_t now_ns) {
  if (step_[static_cast<std::size_t>(i)] < 2 * plan_count_) {
    sendSdo(i, now_ns);
    return;
  }
  for (int s : step_)
    if (s < 2 * plan_count_) return;
  // Every drive configured and verified: NMT start; SYNC and heartbeat from now on.
  sendNmt(can::NmtCommand::kStart);
  phase_ = Phase::kStarted;
  next_heartbeat_ns_ = now_ns;
  for (auto& d : drives_) d.last_heartbeat_ns = now_ns;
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

void Master::onFrame(const can::Frame& f, std::int64_t now_ns) {
  if (f.error) return;
  const std::uint32_t id = f.id;
  if (f.extended || f.rtr || f.fd) {
    // Nothing the drives send looks like this; with a rig identifier it is counted (a third
    // node, a misconfigured drive), otherwise it is somebody else's traffic.
    if (rigId(id)) ++counters_.malformed_frames;
    return;
  }
  bool decoded = true;
  if (id == can::cob::kSync) {
    // This master is the SYNC producer and does not receive its own frames: any SYNC on the
    // bus is another producer's.
    ++counters_.foreign_syncs;
  } else if (ofDrive(id, can::cob::kTpdo1)) {
    const auto t = can::decodeTpdo1(f);
    if (!t) {
      decoded = false;
    } else {
      DriveView& d = drives_[t->node - 1u];
      const bool late_answer =
          d.judge_first && !d.tpdo_in &&
          std::abs(t->position - d.late_position) < std::abs(t->position - d.fresh_position);
      d.judge_first = false;
      if (late_answer) {
        // The answer to the last SYNC, after this one: not this cycle's length.
        ++d.tpdo_frames;
        ++counters_.late_tpdos;
        ++counters_.tpdos;
        return;
      }
      // The same data again within the cycle, or less than half a period after the last one
      // (a duplicate that crossed the next SYNC: in lockstep the SYNC follows the last TPDO at
      // once), is a duplicate (harmless). Other data in the cycle means two producers or a frame
      // from another cycle. The newest counts.
      const bool same = t->statusword == d.statusword && t->position == d.position;
      const bool soon = now_ns - d.tpdo_ns < static_cast<std::int64_t>(cfg_.period_us) * 500;
      if (same && (d.tpdo_in || soon)) {
        ++counters_.duplicate_tpdos;
      } else {
        ++d.tpdo_frames;
        if (d.tpdo_in) ++counters_.conflicting_tpdos;
      }
      d.tpdo_in = true;
      d.tpdo_ns = now_ns;
      d.statusword = t->statusword;
      d.position = t->position;
      if (phase_ == Phase::kStarted) d.operational_seen = true;
      ++counters_.tpdos;
    }
  } else if (ofDrive(id, can::cob::kEmcy)) {
    if (const auto e = can::decodeEmcy(f)) {
      DriveView& d = drives_[e->node - 1u];
      d.last_emcy = e->error_code;
      ++d.emcys;
      ++counters_.emcys;
    } else {
      decoded = false;
    }
  } else if (ofDrive(id, can::cob::kHeartbeat)) {
    if (const auto hb = can::decodeHeartbeat(f)) {
      DriveView& d = drives_[hb->node - 1u];
      d.nmt = hb->state;
      d.last_heartbeat_ns = now_ns;
      d.heartbeat_lost = false;  // the supervisor latches the loss, not the view
      if (hb->state == can::NmtState::kBootUp && phase_ == Phase::kWaitBootUp) d.booted = true;
      if (phase_ == Phase::kStarted) {
        // Started drives are operational. A boot-up means it reset (its PDO mapping is the
        // default again); another state once it was operational means its PDOs stopped. A
        // pre-operational heartbeat sent before it took the NMT start is not yet a loss.
        const bool operational = hb->state == can::NmtState::kOperational;
        if (operational) {
          d.operational_seen = true;
        } else if (hb->state == can::NmtState::kBootUp || d.operational_seen) {
          d.nmt_lost = true;
          ++counters_.unexpected_nmt;
        }
      }
    } else {
      decoded = false;
    }
  } else if (ofDrive(id, can::cob::kSdoResponse)) {
    if (const auto r = can::decodeSdo(f))
      onSdo(static_cast<int>(id - can::cob::kSdoResponse) - 1, *r, now_ns);
    else
      decoded = false;
  }
  if (!decoded) ++counters_.malformed_frames;
}

void Master::poll(std::int64_t now_ns) {
  switch (phase_) {
    case Phase::kWaitBootUp: {
      bool all = true;
      for (const auto& d : drives_) all = all && d.booted;
      if (all) {
        phase_ = Phase::kConfigure;
        for (int i = 0; i < kDrives; ++i) sendSdo(i, now_ns);
      } else if (now_ns > boot_deadline_ns_) {
        char missing[32] = "";
        int at = 0;
        for (int i = 0; i < kDrives; ++i)
          if (!drives_[static_cast<std::size_t>(i)].booted)
            at += std::snprintf(missing + at, sizeof missing - static_cast<std::size_t>(at), "%s%d",
                                at ? " " : "", i + 1);
        fail("no boot-up from node(s) %s within %lld ms of NMT reset communication", missing,
             static_cast<long long>(cfg_.boot_timeout_ns / kMs));
      }
      break;
    }
    case Phase::kConfigure:
      for (int i = 0; i < kDrives; ++i) {
        const auto k = static_cast<std::size_t>(i);
        if (step_[k] < 2 * plan_count_ && now_ns > sdo_deadline_[k]) {
          const SdoItem& it = plan_[k][static_cast<std::size_t>(step_[k] / 2)];
          outcome_[k][static_cast<std::size_t>(step_[k] / 2)].status = SdoOutcome::Status::kRefused;
          return fail("node %d: no SDO answer for 0x%04X:%u within %lld ms", i + 1, it.index,
                      it.sub, static_cast<long long>(cfg_.sdo_timeout_ns / kMs));
        }
      }
      break;
    case Phase::kStarted:
      if (cfg_.master_heartbeat_ms > 0 && now_ns >= next_heartbeat_ns_) {
        send(*can::encode(can::Heartbeat{can::kMasterNode, can::NmtState::kOperational}));
        ++counters_.heartbeats;
        next_heartbeat_ns_ += cfg_.master_heartbeat_ms * kMs;
        if (next_heartbeat_ns_ <= now_ns)
          next_heartbeat_ns_ = now_ns + cfg_.master_heartbeat_ms * kMs;
      }
      for (auto& d : drives_)
        if (cfg_.drive_heartbeat_timeout_ms > 0 &&
            now_ns - d.last_heartbeat_ns > cfg_.drive_heartbeat_timeout_ms * kMs)
          d.heartbeat_lost = true;
      break;
    default: break;
  }
}

void Master::sendSync(std::int64_t now_ns) {
  (void)now_ns;
  counter_ = static_cast<std::uint8_t>(counter_ % can::kSyncCounterMax + 1);
  for (auto& d : drives_) {
    d.tpdo_in = false;
    d.judge_first = false;
  }
  send(*can::encode(can::Sync{counter_}));
  ++counters_.syncs;
}

void Master::expectAfterMiss(int node, double late_position, double fresh_position) {
  DriveView& d = drives_[static_cast<std::size_t>(node - 1)];
  d.judge_first = true;
  d.late_position = late_position;
  d.fresh_position = fresh_position;
}

bool Master::allTpdosIn() const {
  for (const auto& d : drives_)
    if (!d.tpdo_in) return false;
  return true;
}

void Master::sendRpdos(const std::array<std::uint16_t, kDrives>& controlword,
                       const std::array<std::int16_t, kDrives>& force_per_mille) {
  for (std::size_t i = 0; i < kDrives; ++i) {
    send(*can::encode(
        can::Rpdo1{static_cast<std::uint8_t>(i + 1), controlword[i], force_per_mille[i]}));
    ++counters_.rpdos;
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
