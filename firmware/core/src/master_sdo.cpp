// The master's SDO client (CiA 301): the configuration plan written and read back, drive by
// drive, each row's outcome, and the timeout of an unanswered request.
#include <cmath>
#include <cstdarg>
#include <cstdio>

#include "stewart/can/codec.hpp"
#include "stewart/master/master.hpp"

namespace stewart::master {

namespace {

constexpr std::int64_t kMs = 1'000'000;

}  // namespace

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

bool Master::onSdoFrame(const can::Frame& f, std::int64_t now_ns) {
  const auto r = can::decodeSdo(f);
  if (!r) return false;
  onSdo(static_cast<int>(f.id - can::cob::kSdoResponse) - 1, *r, now_ns);
  return true;
}

/// SDO: a request unanswered within the SDO timeout fails the boot.
void Master::pollConfigure(std::int64_t now_ns) {
  for (int i = 0; i < kDrives; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (step_[k] < 2 * plan_count_ && now_ns > sdo_deadline_[k]) {
      const SdoItem& it = plan_[k][static_cast<std::size_t>(step_[k] / 2)];
      outcome_[k][static_cast<std::size_t>(step_[k] / 2)].status = SdoOutcome::Status::kRefused;
      fail("node %d: no SDO answer for 0x%04X:%u within %lld ms", i + 1, it.index, it.sub,
           static_cast<long long>(cfg_.sdo_timeout_ns / kMs));
      return;
    }
  }
}

}  // namespace stewart::master
