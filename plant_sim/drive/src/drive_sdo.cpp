// The emulated drive's SDO server (CiA 301): expedited uploads and downloads of its object
// dictionary, each refused with the abort code CiA 301 gives.
#include <algorithm>
#include <cmath>
#include <limits>

#include "drive_detail.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {

using namespace detail;  // NOLINT: the drive's internal helpers (drive_detail.hpp)

std::uint32_t Drive::checkDownload(const OdEntry& e, std::uint32_t v) const {
  const std::uint16_t i = e.index;
  if (isPdoComm(i) || isPdoMap(i)) return checkPdoDownload(e, v);
  switch (i) {
    case obj::kSyncOverflow: return v == 0 || (v >= 2 && v <= 240) ? 0 : abort::kValueRange;
    case obj::kAbortConnection: {
      const auto o = static_cast<std::int16_t>(v);
      return o >= 0 && o <= 3 ? 0 : abort::kValueRange;
    }
    case obj::kMode: return v == obj::kModeCst ? 0 : abort::kValueRange;
    // Of CiA 402's option codes this drive has 0 (disable drive function at once) and 2 (slow
    // down on the quick stop ramp): a value it does not implement is refused, not ignored.
    case obj::kQuickStopOption:
    case obj::kFaultReactionOption: {
      const auto o = static_cast<std::int16_t>(v);
      return o == 0 || o == 2 ? 0 : abort::kValueRange;
    }
    case obj::kQuickStopDeceleration: return v > 0 ? 0 : abort::kValueTooLow;
    case obj::kRatedForce: return v > 0 ? 0 : abort::kValueRange;
    case obj::kMaxForce: return v <= 32767 ? 0 : abort::kValueRange;
    default: return 0;
  }
}

void Drive::afterDownload(const OdEntry& e, std::int64_t now_ns) {
  switch (e.index) {
    case obj::kMode: od_.set(obj::kModeDisplay, 0, e.value); break;
    case obj::kProducerHeartbeat: next_heartbeat_ns_ = now_ns + e.value * kMs; break;
    case obj::kConsumerHeartbeat: master_seen_ = false; break;
    case obj::kControlword: applyControlword(static_cast<std::uint16_t>(e.value), now_ns); break;
    default: break;
  }
}

void Drive::onSdo(const can::Frame& f, std::int64_t now_ns) {
  ++counters_.sdo_requests;
  auto reply = [&](can::SdoKind kind, std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                   std::uint8_t size) {
    can::Sdo r;
    r.node = node_;
    r.to_server = false;
    r.kind = kind;
    r.index = index;
    r.subindex = sub;
    r.value = value;
    r.size = size;
    if (kind == can::SdoKind::kAbort) ++counters_.sdo_aborts;
    send(*can::encode(r));
  };
  const auto req = can::decodeSdo(f);
  if (!req) {
    // Segmented, block or unknown transfers: abort, naming the object the request named.
    const auto index = static_cast<std::uint16_t>(f.len >= 3 ? f.data[1] | (f.data[2] << 8) : 0);
    const std::uint8_t sub = f.len >= 4 ? f.data[3] : 0;
    reply(can::SdoKind::kAbort, index, sub, abort::kBadCommand, 0);
    return;
  }
  const can::Sdo& q = *req;
  if (q.kind == can::SdoKind::kAbort) return;  // the client gave up; nothing to answer
  OdEntry* e = od_.find(q.index, q.subindex);
  auto missing = [&] { return od_.hasIndex(q.index) ? abort::kNoSubindex : abort::kNoObject; };
  if (q.kind == can::SdoKind::kUpload) {
    if (!e) return reply(can::SdoKind::kAbort, q.index, q.subindex, missing(), 0);
    return reply(can::SdoKind::kUploadReply, q.index, q.subindex, e->value, e->size);
  }
  if (q.kind != can::SdoKind::kDownload)
    return reply(can::SdoKind::kAbort, q.index, q.subindex, abort::kBadCommand, 0);
  if (!e) return reply(can::SdoKind::kAbort, q.index, q.subindex, missing(), 0);
  if (e->access == Access::kRo)
    return reply(can::SdoKind::kAbort, q.index, q.subindex, abort::kReadOnly, 0);
  if (q.size != e->size) {  // the size the request indicated is not the object's
    return reply(can::SdoKind::kAbort, q.index, q.subindex,
                 q.size > e->size ? abort::kLengthTooHigh : abort::kLengthTooLow, 0);
  }
  if (const std::uint32_t code = checkDownload(*e, q.value); code != 0)
    return reply(can::SdoKind::kAbort, q.index, q.subindex, code, 0);
  e->value = q.value;
  reply(can::SdoKind::kDownloadAck, q.index, q.subindex, 0, 0);
  afterDownload(*e, now_ns);
}

}  // namespace stewart::drive
