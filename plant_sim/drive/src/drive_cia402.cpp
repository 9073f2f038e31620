// The emulated drive's faults and stops (CiA 402 with CiA 301 EMCY): the error register and
// EMCY, the quick stop and fault reactions, STO, and the controlword's transitions.
#include <algorithm>
#include <cmath>
#include <limits>

#include "drive_detail.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {

using namespace detail;  // NOLINT: the drive's internal helpers (drive_detail.hpp)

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

void Drive::reportOverrun() {
  if (!powered_ || (nmt_ != NmtState::kPreOperational && nmt_ != NmtState::kOperational)) return;
  reportError(emcy::kPhysicsOverrun, 0, kRegManufacturer);
}

}  // namespace stewart::drive
