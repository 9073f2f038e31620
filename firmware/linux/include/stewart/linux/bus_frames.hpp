// A frame from a SocketCAN-format bus to the controller application: an error frame reports the
// CAN controller's state, any other goes to the master. stewart-controller takes its socket's
// frames so, and stewart-sil its in-memory bus's (the fault bridge injects error frames there).
#pragma once

#include <cstdint>

#include "stewart/can/socketcan.hpp"
#include "stewart/controller/controller.hpp"

namespace stewart::linux_rt {

/// `f` received at `t_ns` [ns]: an error frame's state (bus-off is a bus-down fault until the
/// restart) to Controller::onBusState, any other frame to Controller::onFrame.
inline void deliverFrame(controller::Controller& ctl, const can::Frame& f, std::int64_t t_ns) {
  if (!f.error) return ctl.onFrame(f, t_ns);
  if (const auto st = can::busStateOf(can::decodeErrorFrame(f))) ctl.onBusState(*st);
}

}  // namespace stewart::linux_rt
