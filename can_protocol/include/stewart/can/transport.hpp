// The bus as the controller and the drives see it: send and receive frames, count what was lost.
// Implementations: SocketCanTransport (real or virtual SocketCAN) and MemoryBus (in-process).
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>

#include "stewart/can/frame.hpp"

namespace stewart::can {

enum class SendStatus {
  kOk,
  kBufferFull,   ///< ENOBUFS: the interface queue is full; the frame was not sent (counted)
  kNetworkDown,  ///< ENETDOWN: the interface is down; the frame was not sent (counted)
  kTooLong,      ///< an FD frame on a classic transport, or a length the medium cannot carry
};

enum class ReceiveStatus {
  kFrame,        ///< a frame (data or error frame) was received
  kTimeout,      ///< nothing within the timeout
  kNetworkDown,  ///< ENETDOWN: the interface went down
};

/// A CAN controller's fault confinement state (ISO 11898-1) as its error frames report it:
/// error active, warning (a counter at 96), error passive (at 128), bus-off (TEC above 255: the
/// node sends nothing until it is restarted).
enum class BusState : std::uint8_t { kActive, kWarning, kPassive, kBusOff };

struct TransportStats {
  std::uint64_t sent = 0;
  std::uint64_t received = 0;
  std::uint64_t kernel_drops = 0;  ///< frames the kernel dropped for this socket (SO_RXQ_OVFL)
  std::uint64_t queue_drops = 0;   ///< frames dropped by a full in-memory queue
  std::uint64_t buffer_full = 0;   ///< sends refused with ENOBUFS
  std::uint64_t network_down = 0;  ///< sends or receives that met ENETDOWN
  std::uint64_t error_frames = 0;  ///< error frames received
};

/// An acceptance filter: a frame passes if (frame id & mask) == (id & mask).
struct IdFilter {
  std::uint32_t id = 0;
  std::uint32_t mask = 0;
};

class Transport {
 public:
  virtual ~Transport() = default;
  virtual SendStatus send(const Frame& frame) = 0;
  /// Waits up to `timeout` (zero: poll) for a frame; fills `out` on kFrame.
  virtual ReceiveStatus receive(Frame& out, std::chrono::nanoseconds timeout) = 0;
  virtual TransportStats stats() const = 0;
};

}  // namespace stewart::can
