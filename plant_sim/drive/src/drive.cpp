// The emulated drive's CANopen device (CiA 301 NMT, heartbeat, SDO server, PDOs, EMCY) around its
// CiA 402 power state machine: power-on and boot-up, the frames' dispatch to each service
// (drive_nmt.cpp, drive_sdo.cpp, drive_pdo.cpp, drive_cia402.cpp) and the poll. Semantics and
// codes: can_protocol/spec.md.
#include "stewart/drive/drive.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "drive_detail.hpp"
#include "stewart/can/codec.hpp"

namespace stewart::drive {
using namespace detail;  // NOLINT: the drive's internal helpers (drive_detail.hpp)

Drive::Drive(std::uint8_t node, const DriveSettings& settings, can::Transport& tx)
    : node_(node), settings_(settings), tx_(tx), od_(node) {
  od_.setDefault(obj::kEncoderResolution, 1, settings.encoder_increments_per_rev);
}

std::int64_t Drive::cyclePeriodNs() const {
  return static_cast<std::int64_t>(od_.get(obj::kCyclePeriod)) * 1000;
}

void Drive::send(const can::Frame& f) {
  if (tx_.send(f) != can::SendStatus::kOk) ++counters_.send_failures;
}

void Drive::powerOn(std::int64_t now_ns) {
  powered_ = true;
  od_.resetAll();
  psm_ = PowerStateMachine();
  reaction_pending_ = false;
  stopping_ = false;
  bootUp(now_ns);
}

void Drive::bootUp(std::int64_t now_ns) {
  nmt_ = NmtState::kBootUp;
  send(*can::encode(can::Heartbeat{node_, NmtState::kBootUp}));
  nmt_ = NmtState::kPreOperational;
  next_heartbeat_ns_ = now_ns + od_.get(obj::kProducerHeartbeat) * kMs;
  master_seen_ = false;
  sync_seen_ = false;
  sync_lost_ = false;
  rpdo_pending_ = pending_has_controlword_ = pending_has_target_ = rpdo_since_sync_ = false;
  syncs_without_rpdo_ = 0;
  for (auto& t : tpdo_) t = TpdoState{};
  updateStatusword();
}

void Drive::updateStatusword() {
  od_.set(obj::kStatusword, 0, psm_.statusword());
}

ForceCommand Drive::force() const {
  ForceCommand c;
  const double rated_N = od_.get(obj::kRatedForce) / 1000.0;  // 0x6076 is in mN
  c.max_force_N = od_.get(obj::kMaxForce) * rated_N / 1000.0;
  c.target_N = std::clamp(od_.getSigned(obj::kTargetForce) * rated_N / 1000.0, -c.max_force_N,
                          c.max_force_N);
  if (psm_.state() == State::kOperationEnabled)
    c.mode = ForceCommand::Mode::kTarget;
  else if (stopping_ &&
           (psm_.state() == State::kQuickStopActive || psm_.state() == State::kFaultReactionActive))
    c.mode = ForceCommand::Mode::kStop;
  c.decel_inc_per_s2 = od_.get(obj::kQuickStopDeceleration);
  return c;
}

void Drive::onFrame(const can::Frame& f, std::int64_t now_ns) {
  if (f.error || f.extended || f.rtr) return;
  if (f.id == can::cob::kNmt) {
    if (const auto m = can::decodeNmt(f); m && (m->node == 0 || m->node == node_))
      onNmt(*m, now_ns);
  } else if (!powered_) {
    return;
  } else if (f.id == can::cob::kSdoRequest + node_) {
    if (nmt_ == NmtState::kPreOperational || nmt_ == NmtState::kOperational) onSdo(f, now_ns);
  } else if (f.id == can::cob::kHeartbeat + can::kMasterNode) {
    if (const auto hb = can::decodeHeartbeat(f)) onHeartbeat(*hb, now_ns);
  } else if (nmt_ == NmtState::kOperational) {
    for (int k = 0; k < kPdos; ++k) {
      const std::uint32_t cob = od_.get(at(obj::kRpdoComm, k), 1);
      if ((cob & kPdoInvalid) == 0 && f.id == (cob & 0x7FF)) {
        onRpdo(k, f, now_ns);
        break;
      }
    }
  }
  eventTpdos(now_ns);  // an NMT start, an SDO write or an RPDO may have changed what they map
}

void Drive::poll(std::int64_t now_ns) {
  if (!powered_) return;
  heartbeatIfDue(now_ns);
  pollWatchdogs(now_ns);
  eventTpdos(now_ns);
}

void Drive::pollSends(std::int64_t now_ns) {
  if (!powered_) return;
  heartbeatIfDue(now_ns);
  eventTpdos(now_ns);
}

std::int64_t Drive::nextDeadline() const {
  if (!powered_) return kNever;
  std::int64_t t = nextWatchdogDeadline();
  if (od_.get(obj::kProducerHeartbeat) > 0) t = std::min(t, next_heartbeat_ns_);
  // Event-driven TPDOs: the end of an inhibit time or an event timer.
  if (nmt_ == NmtState::kOperational && !tpdo_dropped_) {
    for (int k = 0; k < kPdos; ++k) {
      const std::uint16_t comm = at(obj::kTpdoComm, k);
      const TpdoState& st = tpdo_[static_cast<std::size_t>(k)];
      if ((od_.get(comm, 1) & kPdoInvalid) || od_.get(comm, 2) < 254 || !st.sent) continue;
      can::Frame f;
      buildTpdo(k, f);
      const std::uint32_t inhibit = od_.get(comm, 3);
      if (inhibit > 0 && !sameFrame(f, st.last))  // a change waits for its inhibit time
        t = std::min(t, st.last_ns + std::int64_t{inhibit} * 100'000);
      if (const std::uint32_t event = od_.get(comm, 5); event > 0)
        t = std::min(t, st.last_ns + std::int64_t{event} * kMs);
    }
  }
  return t;
}

}  // namespace stewart::drive
