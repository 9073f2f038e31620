// SocketCAN raw-socket transport: classic and CAN FD, kernel receive timestamps, SO_RCVBUF sized
// for the traffic, SO_RXQ_OVFL drop counting, error frames, kernel id filters. Linux only.
#pragma once

#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include "stewart/can/transport.hpp"

namespace stewart::can {

/// Opening or configuring a socket failed: names the interface, the step and the errno.
class TransportError : public std::system_error {
 public:
  TransportError(const std::string& iface, const std::string& step, int err);
  const std::string& interface() const { return iface_; }
  int errnoValue() const { return code().value(); }

 private:
  std::string iface_;
};

/// Decoded content of a SocketCAN error frame (linux/can/error.h classes).
struct ErrorFrameInfo {
  bool tx_timeout = false, lost_arbitration = false, controller = false, protocol = false;
  bool transceiver = false, no_ack = false, bus_off = false, bus_error = false, restarted = false;
  bool rx_overflow = false, tx_overflow = false, warning = false, passive = false;
  bool active = false;  ///< CAN_ERR_CRTL_ACTIVE: back to error active
  std::uint8_t tx_error_count = 0, rx_error_count = 0;
  std::string describe() const;
};
ErrorFrameInfo decodeErrorFrame(const Frame& f);
/// The fault confinement state an error frame reports, if it reports one: bus-off, a restart
/// or a return to error active (active), error passive, warning. Other classes (protocol
/// violations, lost arbitration, no ACK...) change no state.
std::optional<BusState> busStateOf(const ErrorFrameInfo& e);

struct SocketCanOptions {
  bool fd = false;                ///< enable CAN FD frames (CAN_RAW_FD_FRAMES)
  int rcvbuf_bytes = 0;           ///< SO_RCVBUF(FORCE) size; 0 = kernel default
  std::vector<IdFilter> filters;  ///< empty = receive everything
  bool error_frames = true;       ///< receive error frames (all classes)
  bool receive_own = false;       ///< CAN_RAW_RECV_OWN_MSGS
  /// ENOBUFS policy: wait up to this long for room, then return kBufferFull (0: never wait).
  std::chrono::nanoseconds enobufs_wait{0};
};

class SocketCanTransport final : public Transport {
 public:
  /// Throws TransportError (e.g. EAFNOSUPPORT without CAN in the kernel, ENODEV for a missing
  /// interface).
  SocketCanTransport(const std::string& iface, const SocketCanOptions& options = {});
  ~SocketCanTransport() override;
  SocketCanTransport(const SocketCanTransport&) = delete;
  SocketCanTransport& operator=(const SocketCanTransport&) = delete;

  SendStatus send(const Frame& frame) override;
  ReceiveStatus receive(Frame& out, std::chrono::nanoseconds timeout) override;
  TransportStats stats() const override { return stats_; }
  int rcvbufBytes() const;  ///< what the kernel granted
  int fd() const { return fd_; }

 private:
  std::string iface_;
  SocketCanOptions options_;
  int fd_ = -1;
  std::uint32_t last_ovfl_ = 0;
  TransportStats stats_;
};

}  // namespace stewart::can
