// The CiA 402 power state machine of one emulated drive, driven by the controlword (pure: no
// I/O, no clock). The drive applies force only in "operation enabled"; a fault or a quick stop
// takes it out of that state as CiA 402 says. The rest of the drive (NMT, SDO, PDOs): drive.hpp.
#pragma once

#include <cstdint>

#include "stewart/can/cia402.hpp"

namespace stewart::drive {

using can::cia402::State;

class PowerStateMachine {
 public:
  /// After power-up the drive passes "not ready to switch on" to "switch on disabled" by itself.
  PowerStateMachine() = default;

  /// Applies a controlword (0x6040); returns the new state. Fault reset acts on the rising edge
  /// of bit 7, and only in "fault".
  State onControlword(std::uint16_t controlword);
  /// A fault (following error, SYNC or RPDO timeout, stroke limit...): fault reaction, then fault.
  void onFault();
  /// The fault reaction (or a quick stop ramp) has finished.
  void onReactionDone();
  /// The power stage was switched off from outside the state machine (safe torque off, a lost
  /// DC link): from any state with voltage enabled to "switch on disabled", as a disable voltage
  /// command would (transitions 7, 9, 10, 12); fault states stay.
  void onPowerStageLost();

  State state() const { return state_; }
  /// Statusword (0x6041): the state bits, plus voltage enabled (bit 4) when powered, and quick
  /// stop (bit 5) set except while a quick stop is active.
  std::uint16_t statusword() const;
  bool appliesForce() const {
    return state_ == State::kOperationEnabled || state_ == State::kQuickStopActive;
  }

 private:
  State state_ = State::kSwitchOnDisabled;
  bool last_fault_reset_bit_ = false;
};

}  // namespace stewart::drive
