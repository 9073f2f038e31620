// The emulated drive's SYNC and PDO services (CiA 301): RPDOs applied at SYNC, the TPDOs it
// sends, and the checks of a PDO's communication and mapping parameters before a write.
#include <algorithm>
#include <cmath>
#include <limits>

#include "drive_detail.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {

using namespace detail;  // NOLINT: the drive's internal helpers (drive_detail.hpp)

void Drive::onRpdo(int k, const can::Frame& f, std::int64_t now_ns) {
  const std::uint16_t map = at(obj::kRpdoMap, k);
  const std::uint32_t n = od_.get(map, 0);
  std::size_t bytes = 0;
  for (std::uint8_t i = 1; i <= n; ++i) bytes += (od_.get(map, i) & 0xFF) / 8;
  if (f.len < bytes) {
    sendEmcy(emcy::kPdoLength, 0);
    return;
  }
  if (f.len > bytes) sendEmcy(emcy::kPdoLengthExceeded, 0);
  bool has_cw = false, has_target = false;
  std::uint16_t cw = 0;
  std::uint32_t target = 0;
  std::size_t pos = 0;
  for (std::uint8_t i = 1; i <= n; ++i) {
    const std::uint32_t m = od_.get(map, i);
    const std::size_t len = (m & 0xFF) / 8;
    std::uint32_t v = 0;
    for (std::size_t b = 0; b < len; ++b)
      v |= static_cast<std::uint32_t>(f.data[pos + b]) << (8 * b);
    pos += len;
    const auto index = static_cast<std::uint16_t>(m >> 16);
    if (index == obj::kControlword) {
      has_cw = true;
      cw = static_cast<std::uint16_t>(v);
    }
    if (index == obj::kTargetForce) {
      has_target = true;
      target = v;
    }
  }
  ++counters_.rpdos_received;
  rpdo_since_sync_ = true;
  if (od_.get(at(obj::kRpdoComm, k), 2) <= 240) {  // synchronous: takes effect at the next SYNC
    rpdo_pending_ = true;
    if (has_cw) {
      pending_has_controlword_ = true;
      pending_controlword_ = cw;
    }
    if (has_target) {
      pending_has_target_ = true;
      pending_target_ = target;
    }
    return;
  }
  if (has_target) od_.set(obj::kTargetForce, 0, target);  // event-driven (254, 255): at once
  if (has_cw) applyControlword(cw, now_ns);
}

void Drive::onBadSync() {
  if (powered_ && nmt_ == NmtState::kOperational) sendEmcy(emcy::kSyncLength, 0);
}

void Drive::onSync(std::uint8_t counter, std::int64_t now_ns, const Sample& s) {
  (void)counter;
  if (!powered_ || nmt_ != NmtState::kOperational) return;
  ++counters_.syncs;
  last_sync_ns_ = now_ns;
  sync_seen_ = true;
  sync_lost_ = false;
  // 0. On the SYNC clock (lockstep) a stop on the ramp lasts its time in SYNC periods.
  endStopIfDue(now_ns, true);
  // 1. Sample (first: a quick stop the RPDOs start now ramps from this SYNC's velocity).
  od_.set(obj::kPosition, 0, static_cast<std::uint32_t>(s.position));
  od_.set(obj::kVelocity, 0, static_cast<std::uint32_t>(s.velocity));
  od_.set(obj::kForceActual, 0, static_cast<std::uint16_t>(s.force_actual));
  // 2. The synchronous RPDOs of the last cycle take effect now.
  if (rpdo_pending_) {
    rpdo_pending_ = false;
    if (pending_has_target_) od_.set(obj::kTargetForce, 0, pending_target_);
    if (pending_has_controlword_) applyControlword(pending_controlword_, now_ns);
    pending_has_target_ = pending_has_controlword_ = false;
  }
  if (rpdo_since_sync_) {
    rpdo_since_sync_ = false;
    syncs_without_rpdo_ = 0;
  } else if (psm_.state() == State::kOperationEnabled && settings_.rpdo_timeout_periods > 0 &&
             ++syncs_without_rpdo_ >= settings_.rpdo_timeout_periods) {
    syncs_without_rpdo_ = 0;
    ++counters_.rpdo_timeouts;
    reportError(emcy::kRpdoTimeout, 0, kRegCommunication);
    applyControlword(can::cia402::controlword::kQuickStop, now_ns);
  }
  // 3. The software limits, on this sample.
  if (psm_.state() == State::kOperationEnabled &&
      (s.position < od_.getSigned(obj::kPositionLimit, 1) ||
       s.position > od_.getSigned(obj::kPositionLimit, 2))) {
    raiseFault(emcy::kPositionLimit, now_ns);
  }
  updateStatusword();
  // 4. The synchronous TPDOs due at this SYNC: type 0 when its data changed, 1..240 every
  // that many SYNCs; then the event-driven ones whose data the sample changed.
  for (int k = 0; k < kPdos; ++k) {
    const std::uint16_t comm = at(obj::kTpdoComm, k);
    if (od_.get(comm, 1) & kPdoInvalid) continue;
    const std::uint32_t type = od_.get(comm, 2);
    if (type > 240) continue;
    TpdoState& st = tpdo_[static_cast<std::size_t>(k)];
    can::Frame f;
    buildTpdo(k, f);
    if (type == 0 ? st.sent && sameFrame(f, st.last) : ++st.sync_count < static_cast<int>(type))
      continue;
    st.sync_count = 0;
    if (!tpdo_dropped_) sendTpdo(k, f, now_ns);
  }
  eventTpdos(now_ns);
}

void Drive::buildTpdo(int k, can::Frame& f) const {
  const std::uint16_t map = at(obj::kTpdoMap, k);
  f.id = od_.get(at(obj::kTpdoComm, k), 1) & 0x7FF;
  const std::uint32_t n = od_.get(map, 0);
  std::size_t pos = 0;
  for (std::uint8_t i = 1; i <= n; ++i) {
    const std::uint32_t m = od_.get(map, i);
    if (m == 0) continue;  // an empty entry maps nothing (CiA 301 allows it)
    const std::uint32_t v =
        od_.get(static_cast<std::uint16_t>(m >> 16), static_cast<std::uint8_t>((m >> 8) & 0xFF));
    for (std::size_t b = 0; b < (m & 0xFF) / 8; ++b)
      f.data[pos++] = static_cast<std::uint8_t>(v >> (8 * b));
  }
  f.len = static_cast<std::uint8_t>(pos);
  if (settings_.fd && k == 1) f.fd = f.brs = true;  // TPDO2 (velocity, force) on a CAN FD bus
}

void Drive::sendTpdo(int k, const can::Frame& f, std::int64_t now_ns) {
  send(f);
  ++counters_.tpdos_sent;
  TpdoState& st = tpdo_[static_cast<std::size_t>(k)];
  st.sent = true;
  st.last = f;
  st.last_ns = now_ns;
}

void Drive::eventTpdos(std::int64_t now_ns) {
  if (!powered_ || nmt_ != NmtState::kOperational || tpdo_dropped_) return;
  for (int k = 0; k < kPdos; ++k) {
    const std::uint16_t comm = at(obj::kTpdoComm, k);
    if ((od_.get(comm, 1) & kPdoInvalid) || od_.get(comm, 2) < 254) continue;
    TpdoState& st = tpdo_[static_cast<std::size_t>(k)];
    const std::int64_t inhibit_ns = std::int64_t{od_.get(comm, 3)} * 100'000;  // 100 us units
    const std::int64_t event_ns = std::int64_t{od_.get(comm, 5)} * kMs;
    if (st.sent && now_ns - st.last_ns < inhibit_ns) continue;
    can::Frame f;
    buildTpdo(k, f);
    const bool timer = event_ns > 0 && now_ns - st.last_ns >= event_ns;
    if (!st.sent || timer || !sameFrame(f, st.last)) sendTpdo(k, f, now_ns);
  }
}

bool Drive::entryMappable(std::uint32_t m, bool receive) const {
  if (m == 0) return true;  // an empty entry (length 0), as CANopenNode and Lely accept
  const OdEntry* e =
      od_.find(static_cast<std::uint16_t>(m >> 16), static_cast<std::uint8_t>((m >> 8) & 0xFF));
  return e && e->pdo_mappable && (m & 0xFF) == 8u * e->size &&
         (!receive || e->access == Access::kRww);
}

std::uint32_t Drive::checkMapping(std::uint16_t map, bool receive, std::uint32_t count) const {
  if (count > kMaxMapped) return abort::kMappingTooLong;
  std::uint32_t bits = 0;
  for (std::uint8_t i = 1; i <= count; ++i) {
    const std::uint32_t m = od_.get(map, i);
    if (!entryMappable(m, receive)) return abort::kCannotMap;
    bits += m & 0xFF;
  }
  if (bits > 64) return abort::kMappingTooLong;  // a classic frame holds 8 bytes
  return count > 0 && bits == 0 ? abort::kValueRange : 0;
}

// The CiA 301 PDO rules, refused with the codes Lely's CANopen stack answers (lely/co rpdo.c and
// tpdo.c): a mapping changes only while the PDO is invalid (COB-ID bit 31 set) and its entries
// only while sub-index 0 is 0 (0x06090030; CANopenNode v4 refuses the same writes with
// 0x06010000); a valid PDO's CAN-ID is not changed to another (0x06090030, as both stacks); a PDO
// is made valid only with something mapped and never on a reserved CAN-ID (both stacks);
// transmission types 241..253 are refused (no RTR-only PDOs here); the inhibit time only while
// invalid (CANopenNode). Nothing of a PDO changes in operational (0x08000022).
std::uint32_t Drive::checkPdoDownload(const OdEntry& e, std::uint32_t v) const {
  if (nmt_ == NmtState::kOperational) return abort::kWrongState;
  const bool is_comm = isPdoComm(e.index);
  const auto comm = static_cast<std::uint16_t>(is_comm ? e.index : e.index - 0x200);
  const auto map = static_cast<std::uint16_t>(comm + 0x200);
  const bool receive = comm < obj::kTpdoComm;
  const std::uint32_t cob = od_.get(comm, 1);
  const bool valid = (cob & kPdoInvalid) == 0;
  if (is_comm) {
    switch (e.sub) {
      case 1: {
        if ((v & 0x3FFFF800u) != 0) return abort::kValueRange;  // 29-bit IDs, reserved bits
        if (v & kPdoInvalid) return 0;                          // making it invalid: always
        const std::uint32_t id = v & 0x7FF;
        if (valid && id != (cob & 0x7FF)) return abort::kValueRange;
        if (restrictedCanId(id) || od_.get(map, 0) == 0) return abort::kValueRange;
        return 0;
      }
      case 2: return v <= 240 || v >= 254 ? 0 : abort::kValueRange;
      case 3: return valid ? abort::kValueRange : 0;
      default: return 0;  // the event timer, at any time
    }
  }
  if (valid) return abort::kValueRange;  // "PDO must be disabled before mapping configuration"
  if (e.sub == 0) return checkMapping(map, receive, v);
  if (od_.get(map, 0) != 0) return abort::kValueRange;  // sub-index 0 to 0 first
  if ((v & 0xFF) > 64) return abort::kMappingTooLong;
  return entryMappable(v, receive) ? 0 : abort::kCannotMap;
}

}  // namespace stewart::drive
