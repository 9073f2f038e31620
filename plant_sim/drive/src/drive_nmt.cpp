// The emulated drive's NMT slave and error control (CiA 301): NMT commands, its heartbeat
// (producer) and the consumer of the master's, and the watchdogs (SYNC, RPDO, heartbeat).
#include <algorithm>
#include <cmath>
#include <limits>

#include "drive_detail.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {

using namespace detail;  // NOLINT: the drive's internal helpers (drive_detail.hpp)

void Drive::onNmt(const can::Nmt& m, std::int64_t now_ns) {
  if (!powered_) return;
  const bool was_operational = nmt_ == NmtState::kOperational;
  auto leaveOperational = [&] {
    if (was_operational && psm_.appliesForce())
      connectionAbort(emcy::kCommunication, emcy_reason::kNmtLeftOperational, now_ns);
  };
  switch (m.command) {
    case can::NmtCommand::kStart:
      if (!was_operational)
        for (auto& t : tpdo_) t.sent = false;  // event-driven TPDOs go out once on entry
      nmt_ = NmtState::kOperational;
      break;
    case can::NmtCommand::kStop:
      leaveOperational();
      nmt_ = NmtState::kStopped;
      break;
    case can::NmtCommand::kEnterPreOperational:
      leaveOperational();
      nmt_ = NmtState::kPreOperational;
      break;
    case can::NmtCommand::kResetNode: powerOn(now_ns); break;
    case can::NmtCommand::kResetCommunication:
      leaveOperational();
      od_.resetCommunication();
      bootUp(now_ns);
      break;
  }
}

void Drive::onHeartbeat(const can::Heartbeat& hb, std::int64_t now_ns) {
  const std::uint32_t cfg = od_.get(obj::kConsumerHeartbeat, 1);
  if (((cfg >> 16) & 0x7F) != hb.node) return;
  master_seen_ = true;  // monitoring starts with the first heartbeat (CiA 301)
  master_last_ns_ = now_ns;
}

void Drive::heartbeatIfDue(std::int64_t now_ns) {
  const std::int64_t hb_ms = od_.get(obj::kProducerHeartbeat);
  if (hb_ms > 0 && now_ns >= next_heartbeat_ns_) {
    if (!heartbeat_muted_) {
      send(*can::encode(can::Heartbeat{node_, nmt_}));
      ++counters_.heartbeats_sent;
    }
    next_heartbeat_ns_ += hb_ms * kMs;
    if (next_heartbeat_ns_ <= now_ns) next_heartbeat_ns_ = now_ns + hb_ms * kMs;  // no bursts
  }
}

void Drive::pollWatchdogs(std::int64_t now_ns) {
  if (!powered_) return;
  const std::uint32_t cfg = od_.get(obj::kConsumerHeartbeat, 1);
  const std::int64_t consumer_ms = cfg & 0xFFFF;
  if (consumer_ms > 0 && master_seen_ && now_ns - master_last_ns_ > consumer_ms * kMs) {
    master_seen_ = false;  // re-armed by the next heartbeat
    ++counters_.heartbeat_timeouts;
    connectionAbort(emcy::kHeartbeat, 0, now_ns);
  }
  if (settings_.sync_timeout_periods > 0 && sync_seen_ && !sync_lost_ &&
      nmt_ == NmtState::kOperational &&
      now_ns - last_sync_ns_ > settings_.sync_timeout_periods * cyclePeriodNs()) {
    sync_lost_ = true;
    ++counters_.sync_timeouts;
    reportError(emcy::kCommunication, emcy_reason::kSyncTimeout, kRegCommunication);
    if (psm_.state() == State::kOperationEnabled)
      applyControlword(can::cia402::controlword::kQuickStop, now_ns);
  }
  endStopIfDue(now_ns, false);
  if (reaction_pending_) {
    reaction_pending_ = false;
    psm_.onReactionDone();
    updateStatusword();
  }
}

std::int64_t Drive::nextWatchdogDeadline() const {
  if (!powered_) return kNever;
  if (reaction_pending_) return 0;
  std::int64_t t = kNever;
  const std::uint32_t cfg = od_.get(obj::kConsumerHeartbeat, 1);
  if ((cfg & 0xFFFF) > 0 && master_seen_)
    t = std::min(t, master_last_ns_ + static_cast<std::int64_t>(cfg & 0xFFFF) * kMs + 1);
  if (settings_.sync_timeout_periods > 0 && sync_seen_ && !sync_lost_ &&
      nmt_ == NmtState::kOperational)
    t = std::min(t, last_sync_ns_ + settings_.sync_timeout_periods * cyclePeriodNs() + 1);
  if (!settings_.quick_stop_on_sync && stopping_) t = std::min(t, quick_stop_end_ns_);
  return t;
}

}  // namespace stewart::drive
