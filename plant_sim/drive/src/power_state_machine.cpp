// CiA 402 power state machine transitions (numbers as in CiA 402-2, figure "state machine").
#include "stewart/drive/power_state_machine.hpp"

namespace stewart::drive {
namespace {

// Controlword commands by their bit patterns (bit 0 switch on, 1 enable voltage, 2 quick stop
// (active low), 3 enable operation).
bool isShutdown(std::uint16_t cw) {
  return (cw & 0x0087) == 0x0006;
}
bool isSwitchOn(std::uint16_t cw) {
  return (cw & 0x008F) == 0x0007;
}
bool isEnableOperation(std::uint16_t cw) {
  return (cw & 0x008F) == 0x000F;
}
bool isDisableVoltage(std::uint16_t cw) {
  return (cw & 0x0082) == 0x0000;
}
bool isQuickStop(std::uint16_t cw) {
  return (cw & 0x0086) == 0x0002;
}

}  // namespace

State PowerStateMachine::onControlword(std::uint16_t cw) {
  const bool fault_reset = (cw & 0x0080) != 0;
  const bool rising = fault_reset && !last_fault_reset_bit_;
  last_fault_reset_bit_ = fault_reset;
  switch (state_) {
    case State::kFault:
      if (rising) state_ = State::kSwitchOnDisabled;  // 15
      break;
    case State::kFaultReactionActive:
    case State::kNotReadyToSwitchOn: break;  // leave only by themselves
    case State::kSwitchOnDisabled:
      if (isShutdown(cw)) state_ = State::kReadyToSwitchOn;  // 2
      break;
    case State::kReadyToSwitchOn:
      if (isDisableVoltage(cw) || isQuickStop(cw))
        state_ = State::kSwitchOnDisabled;  // 7
      else if (isSwitchOn(cw))
        state_ = State::kSwitchedOn;  // 3
      else if (isEnableOperation(cw))
        state_ = State::kOperationEnabled;  // 3 + 4
      break;
    case State::kSwitchedOn:
      if (isDisableVoltage(cw) || isQuickStop(cw))
        state_ = State::kSwitchOnDisabled;  // 10
      else if (isShutdown(cw))
        state_ = State::kReadyToSwitchOn;  // 6
      else if (isEnableOperation(cw))
        state_ = State::kOperationEnabled;  // 4
      break;
    case State::kOperationEnabled:
      if (isDisableVoltage(cw))
        state_ = State::kSwitchOnDisabled;  // 9
      else if (isQuickStop(cw))
        state_ = State::kQuickStopActive;  // 11
      else if (isShutdown(cw))
        state_ = State::kReadyToSwitchOn;  // 8
      else if (isSwitchOn(cw))
        state_ = State::kSwitchedOn;  // 5 (disable operation)
      break;
    case State::kQuickStopActive:
      if (isDisableVoltage(cw)) state_ = State::kSwitchOnDisabled;  // 12
      break;
  }
  return state_;
}

void PowerStateMachine::onPowerStageLost() {
  if (state_ == State::kReadyToSwitchOn || state_ == State::kSwitchedOn ||
      state_ == State::kOperationEnabled || state_ == State::kQuickStopActive)
    state_ = State::kSwitchOnDisabled;
}

void PowerStateMachine::onFault() {
  if (state_ != State::kFault) state_ = State::kFaultReactionActive;  // 13
}

void PowerStateMachine::onReactionDone() {
  if (state_ == State::kFaultReactionActive)
    state_ = State::kFault;  // 14
  else if (state_ == State::kQuickStopActive)
    state_ = State::kSwitchOnDisabled;  // 12
}

std::uint16_t PowerStateMachine::statusword() const {
  std::uint16_t sw = can::cia402::statuswordOf(state_);
  const bool powered = state_ == State::kReadyToSwitchOn || state_ == State::kSwitchedOn ||
                       state_ == State::kOperationEnabled || state_ == State::kQuickStopActive ||
                       state_ == State::kFaultReactionActive;
  if (powered) sw |= 0x0010;  // voltage enabled
  if (state_ == State::kReadyToSwitchOn || state_ == State::kSwitchedOn ||
      state_ == State::kOperationEnabled)
    sw |= 0x0020;  // quick stop not active
  return sw;
}

}  // namespace stewart::drive
