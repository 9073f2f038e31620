// The emulated drive's CANopen device logic (CiA 301 NMT, heartbeat, SDO server, PDOs, EMCY)
// around its CiA 402 power state machine. Semantics and codes: can_protocol/spec.md.
#include "stewart/drive/drive.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "stewart/can/codec.hpp"

namespace stewart::drive {
namespace {

using can::NmtState;
namespace abort = can::sdo_abort;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::uint8_t kRegGeneric = 0x01, kRegCommunication = 0x10, kRegProfile = 0x20;
constexpr std::uint8_t kRegManufacturer = 0x80;
constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

bool inRange(std::uint16_t i, std::uint16_t base) {
  return i >= base && i < base + kPdos;
}
bool isPdoComm(std::uint16_t i) {
  return inRange(i, obj::kRpdoComm) || inRange(i, obj::kTpdoComm);
}
bool isPdoMap(std::uint16_t i) {
  return inRange(i, obj::kRpdoMap) || inRange(i, obj::kTpdoMap);
}
std::uint16_t at(std::uint16_t base, int k) {
  return static_cast<std::uint16_t>(base + k);
}
/// CAN-IDs CiA 301 reserves for NMT, SYNC, EMCY, TIME, SDO, heartbeat and LSS: never a PDO's.
bool restrictedCanId(std::uint32_t id) {
  return id <= 0x7F || (id >= 0x101 && id <= 0x180) || (id >= 0x581 && id <= 0x5FF) ||
         (id >= 0x601 && id <= 0x67F) || (id >= 0x6E0 && id <= 0x6FF) || id >= 0x701;
}
bool sameFrame(const can::Frame& a, const can::Frame& b) {
  return a.id == b.id && a.len == b.len &&
         std::equal(a.data.begin(), a.data.begin() + a.len, b.data.begin());
}

}  // namespace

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

void Drive::sendEmcy(std::uint16_t code, std::uint8_t reason) {
  can::Emcy e;
  e.node = node_;
  e.error_code = code;
  e.error_register = static_cast<std::uint8_t>(od_.get(obj::kErrorRegister));
  e.vendor[0] = reason;
  send(*can::encode(e));
  ++counters_.emcys_sent;
}

void Drive::reportError(std::uint16_t code, std::uint8_t reason, std::uint8_t register_bits) {
  od_.set(obj::kErrorCode, 0, code);
  od_.set(obj::kErrorRegister, 0, od_.get(obj::kErrorRegister) | kRegGeneric | register_bits);
  sendEmcy(code, reason);
}

void Drive::startStop(std::int64_t now_ns) {
  // The ramp from the velocity of the last sample; a standstill then confirmed over one
  // communication period; then the brake's closing time with the loop still holding.
  const double v = std::abs(static_cast<double>(od_.getSigned(obj::kVelocity)));  // [inc/s]
  const double a = static_cast<double>(od_.get(obj::kQuickStopDeceleration));     // [inc/s^2]
  stop_ns_ = static_cast<std::int64_t>(std::ceil(v / a * 1e9)) + cyclePeriodNs() +
             settings_.brake_close_delay_ns;
  if (settings_.brake) stop_ns_ += settings_.standstill_timeout_ns;  // the brake's feedback first
  stopping_ = true;
  quick_stop_end_ns_ = now_ns + stop_ns_;
  quick_stop_sync_ns_ = 0;
}

void Drive::endStopIfDue(std::int64_t now_ns, bool on_sync) {
  if (!stopping_) return;
  if (psm_.state() != State::kQuickStopActive && psm_.state() != State::kFaultReactionActive) {
    stopping_ = false;  // left by a controlword (disable voltage: transition 12)
    return;
  }
  if (settings_.quick_stop_on_sync != on_sync) return;
  if (on_sync) quick_stop_sync_ns_ += cyclePeriodNs();
  const bool timed_out = on_sync ? quick_stop_sync_ns_ >= stop_ns_ : now_ns >= quick_stop_end_ns_;
  if (!timed_out && !(settings_.brake && brake_closed_)) return;
  stopping_ = false;
  psm_.onReactionDone();  // 12: switch on disabled, or 14: fault
  updateStatusword();
}

void Drive::raiseFault(std::uint16_t code, std::int64_t now_ns) {
  if (psm_.state() == State::kFault || psm_.state() == State::kFaultReactionActive) return;
  const State before = psm_.state();
  psm_.onFault();
  // 0x605E = 2: an enabled drive slows down on the quick stop ramp and holds while its brake
  // closes (a quick stop already under way goes on); 0 (or a drive not enabled): the power
  // stage off at once, the leg left to the brake.
  const bool moving = before == State::kOperationEnabled || before == State::kQuickStopActive;
  if (moving && od_.getSigned(obj::kFaultReactionOption) == 2) {
    if (!stopping_) startStop(now_ns);
  } else {
    stopping_ = false;
    reaction_pending_ = true;
  }
  updateStatusword();
  const std::uint8_t reg = (code & 0xFF00) == 0x8100   ? kRegCommunication
                           : (code & 0xF000) == 0x8000 ? kRegProfile
                                                       : 0;
  reportError(code, 0, reg);
}

void Drive::connectionAbort(std::uint16_t code, std::uint8_t reason, std::int64_t now_ns) {
  const std::int16_t option = static_cast<std::int16_t>(od_.getSigned(obj::kAbortConnection));
  if (option == 1) {  // fault
    raiseFault(code, now_ns);
    return;
  }
  reportError(code, reason, kRegCommunication);
  if (option == 2) applyControlword(can::cia402::controlword::kDisableVoltage, now_ns);
  if (option == 3 && psm_.state() == State::kOperationEnabled)
    applyControlword(can::cia402::controlword::kQuickStop, now_ns);
}

void Drive::setSafeTorqueOff(bool on) {
  sto_ = on;
  if (!on) return;
  psm_.onPowerStageLost();
  stopping_ = false;
  reaction_pending_ = false;
  updateStatusword();
}

void Drive::applyControlword(std::uint16_t cw, std::int64_t now_ns) {
  if (sto_) {  // the power stage cannot be switched on: the state stays switch on disabled
    od_.set(obj::kControlword, 0, cw);
    return;
  }
  const State before = psm_.state();
  const bool reset_edge = (cw & can::cia402::controlword::kFaultReset) != 0 &&
                          (od_.get(obj::kControlword) & can::cia402::controlword::kFaultReset) == 0;
  od_.set(obj::kControlword, 0, cw);
  const State after = psm_.onControlword(cw);
  if (after == State::kQuickStopActive && before != State::kQuickStopActive) {
    if (od_.getSigned(obj::kQuickStopOption) == 0)
      psm_.onReactionDone();  // 0x605A = 0, disable drive function: 12 at once, brake only
    else
      startStop(now_ns);  // 2: slow down on the quick stop ramp, then 12
  }
  if (psm_.state() != State::kQuickStopActive && psm_.state() != State::kFaultReactionActive)
    stopping_ = false;
  if (reset_edge && od_.get(obj::kErrorRegister) != 0 && after != State::kFault &&
      after != State::kFaultReactionActive) {
    od_.set(obj::kErrorRegister, 0, 0);
    od_.set(obj::kErrorCode, 0, 0);
    sendEmcy(emcy::kReset, 0);
  }
  updateStatusword();
}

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

void Drive::reportOverrun() {
  if (!powered_ || (nmt_ != NmtState::kPreOperational && nmt_ != NmtState::kOperational)) return;
  reportError(emcy::kPhysicsOverrun, 0, kRegManufacturer);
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
