// The master's NMT and error control (CiA 301): reset communication and the boot-ups, NMT
// start, the master's heartbeat and the consumer of each drive's.
#include <cmath>
#include <cstdarg>
#include <cstdio>

#include "stewart/can/codec.hpp"
#include "stewart/master/master.hpp"

namespace stewart::master {

namespace {

constexpr std::int64_t kMs = 1'000'000;

}  // namespace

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

bool Master::onHeartbeat(const can::Frame& f, std::int64_t now_ns) {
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
    return true;
  }
  return false;
}

/// NMT: every drive's boot-up, then the configuration; or the boot's timeout.
void Master::pollBoot(std::int64_t now_ns) {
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
}

/// Error control: the master's heartbeat (producer) and each drive's (consumer).
void Master::pollStarted(std::int64_t now_ns) {
  if (cfg_.master_heartbeat_ms > 0 && now_ns >= next_heartbeat_ns_) {
    send(*can::encode(can::Heartbeat{can::kMasterNode, can::NmtState::kOperational}));
    ++counters_.heartbeats;
    next_heartbeat_ns_ += cfg_.master_heartbeat_ms * kMs;
    if (next_heartbeat_ns_ <= now_ns) next_heartbeat_ns_ = now_ns + cfg_.master_heartbeat_ms * kMs;
  }
  for (auto& d : drives_)
    if (cfg_.drive_heartbeat_timeout_ms > 0 &&
        now_ns - d.last_heartbeat_ns > cfg_.drive_heartbeat_timeout_ms * kMs)
      d.heartbeat_lost = true;
}

}  // namespace stewart::master
