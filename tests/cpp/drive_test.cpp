// The CiA 402 power state machine of the emulated drive: the enable sequence of spec.md, every
// way out of "operation enabled", faults and the fault reset on the rising edge only. The
// statuswords it reports decode to its state through the protocol's own masks.
#include <gtest/gtest.h>

#include <vector>

#include "stewart/can/cia402.hpp"
#include "stewart/drive/power_state_machine.hpp"

namespace stewart::drive {
namespace {

namespace cw = can::cia402::controlword;

PowerStateMachine enabled() {
  PowerStateMachine m;
  m.onControlword(cw::kShutdown);
  m.onControlword(cw::kSwitchOn);
  m.onControlword(cw::kEnableOperation);
  return m;
}

TEST(PowerStateMachine, EnableSequenceOfTheSpec) {
  PowerStateMachine m;
  EXPECT_EQ(m.state(), State::kSwitchOnDisabled);
  EXPECT_FALSE(m.appliesForce());
  EXPECT_EQ(m.onControlword(cw::kSwitchOn), State::kSwitchOnDisabled);  // out of order: ignored
  EXPECT_EQ(m.onControlword(cw::kShutdown), State::kReadyToSwitchOn);
  EXPECT_EQ(m.onControlword(cw::kSwitchOn), State::kSwitchedOn);
  EXPECT_FALSE(m.appliesForce());
  EXPECT_EQ(m.onControlword(cw::kEnableOperation), State::kOperationEnabled);
  EXPECT_TRUE(m.appliesForce());
  EXPECT_EQ(can::cia402::stateOf(m.statusword()), State::kOperationEnabled);
  EXPECT_EQ(m.statusword(), 0x0037);  // operation enabled + voltage enabled + quick stop bit
}

TEST(PowerStateMachine, WaysOutOfOperationEnabled) {
  auto m = enabled();
  EXPECT_EQ(m.onControlword(cw::kDisableOperation), State::kSwitchedOn);
  m = enabled();
  EXPECT_EQ(m.onControlword(cw::kShutdown), State::kReadyToSwitchOn);
  m = enabled();
  EXPECT_EQ(m.onControlword(cw::kDisableVoltage), State::kSwitchOnDisabled);
  m = enabled();
  EXPECT_EQ(m.onControlword(cw::kQuickStop), State::kQuickStopActive);
  EXPECT_EQ(m.statusword() & 0x0020, 0);  // quick stop bit low while active
  EXPECT_EQ(can::cia402::stateOf(m.statusword()), State::kQuickStopActive);
  m.onReactionDone();
  EXPECT_EQ(m.state(), State::kSwitchOnDisabled);
}

TEST(PowerStateMachine, APowerStageLostFromOutsideEndsInSwitchOnDisabledFaultsStay) {
  auto m = enabled();
  m.onPowerStageLost();
  EXPECT_EQ(m.state(), State::kSwitchOnDisabled);
  EXPECT_EQ(m.statusword() & 0x0010, 0);  // no voltage enabled
  m = enabled();
  m.onControlword(cw::kQuickStop);
  m.onPowerStageLost();
  EXPECT_EQ(m.state(), State::kSwitchOnDisabled);
  m = enabled();
  m.onFault();
  m.onReactionDone();
  m.onPowerStageLost();
  EXPECT_EQ(m.state(), State::kFault);
}

TEST(PowerStateMachine, FaultAndResetOnTheRisingEdgeOnly) {
  auto m = enabled();
  m.onFault();
  EXPECT_EQ(m.state(), State::kFaultReactionActive);
  EXPECT_EQ(m.onControlword(cw::kFaultReset), State::kFaultReactionActive);  // not yet
  m.onReactionDone();
  EXPECT_EQ(m.state(), State::kFault);
  EXPECT_FALSE(m.appliesForce());
  EXPECT_EQ(can::cia402::stateOf(m.statusword()), State::kFault);
  // Bit 7 was already high: holding it is not a rising edge.
  EXPECT_EQ(m.onControlword(cw::kFaultReset), State::kFault);
  EXPECT_EQ(m.onControlword(cw::kEnableOperation), State::kFault);        // re-enable needs a reset
  EXPECT_EQ(m.onControlword(cw::kFaultReset), State::kSwitchOnDisabled);  // 0 -> 1
  EXPECT_EQ(m.onControlword(cw::kShutdown), State::kReadyToSwitchOn);
}

TEST(PowerStateMachine, EveryStatuswordDecodesToItsState) {
  auto m = enabled();
  for (std::uint16_t c : {cw::kDisableOperation, cw::kShutdown, cw::kDisableVoltage}) {
    m.onControlword(c);
    EXPECT_EQ(can::cia402::stateOf(m.statusword()), m.state());
  }
  m.onFault();
  EXPECT_EQ(can::cia402::stateOf(m.statusword()), State::kFaultReactionActive);
}

// Every command in every state against CiA 402-2's transition table: a command that the table
// does not allow from a state changes nothing (no transition, no fault), as in a CiA 402 drive.
TEST(PowerStateMachine, EveryCommandFromEveryStateFollowsTheTransitionTable) {
  using S = State;
  const std::uint16_t cmds[] = {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation,
                                cw::kDisableVoltage, cw::kQuickStop};
  struct Row {
    const char* name;
    std::vector<std::uint16_t> reach;
    S next[5];  // after shutdown, switch on (= disable operation), enable operation,
                // disable voltage, quick stop
  };
  const Row rows[] = {
      {"switch on disabled",
       {},
       {S::kReadyToSwitchOn, S::kSwitchOnDisabled, S::kSwitchOnDisabled, S::kSwitchOnDisabled,
        S::kSwitchOnDisabled}},  // 2
      {"ready to switch on",
       {cw::kShutdown},
       {S::kReadyToSwitchOn, S::kSwitchedOn, S::kOperationEnabled, S::kSwitchOnDisabled,
        S::kSwitchOnDisabled}},  // 3, 3+4, 7, 7
      {"switched on",
       {cw::kShutdown, cw::kSwitchOn},
       {S::kReadyToSwitchOn, S::kSwitchedOn, S::kOperationEnabled, S::kSwitchOnDisabled,
        S::kSwitchOnDisabled}},  // 6, 4, 10, 10
      {"operation enabled",
       {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation},
       {S::kReadyToSwitchOn, S::kSwitchedOn, S::kOperationEnabled, S::kSwitchOnDisabled,
        S::kQuickStopActive}},  // 8, 5, 9, 11
      {"quick stop active",
       {cw::kShutdown, cw::kSwitchOn, cw::kEnableOperation, cw::kQuickStop},
       {S::kQuickStopActive, S::kQuickStopActive, S::kQuickStopActive, S::kSwitchOnDisabled,
        S::kQuickStopActive}},  // 12 only (16 needs a quick stop option code 5..8)
  };
  for (const Row& r : rows) {
    for (int c = 0; c < 5; ++c) {
      PowerStateMachine m;
      for (std::uint16_t w : r.reach) m.onControlword(w);
      EXPECT_EQ(m.onControlword(cmds[c]), r.next[c])
          << r.name << ", command 0x" << std::hex << cmds[c];
    }
  }
}

}  // namespace
}  // namespace stewart::drive
