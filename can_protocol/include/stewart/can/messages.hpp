// Typed messages of the rig's CANopen subset (can_protocol/spec.md), one struct per frame kind.
// Units: positions in encoder increments, forces in per-mille of the rated force 0x6076.
#pragma once

#include <array>
#include <cstdint>
#include <variant>

namespace stewart::can {

inline constexpr std::uint8_t kMasterNode = 127;
inline constexpr std::uint8_t kSyncCounterMax = 240;  ///< 0x1019

namespace cob {
inline constexpr std::uint32_t kNmt = 0x000;
inline constexpr std::uint32_t kSync = 0x080;
inline constexpr std::uint32_t kEmcy = 0x080;  ///< + node
inline constexpr std::uint32_t kTpdo1 = 0x180;
inline constexpr std::uint32_t kRpdo1 = 0x200;
inline constexpr std::uint32_t kTpdo2 = 0x280;
inline constexpr std::uint32_t kSdoResponse = 0x580;
inline constexpr std::uint32_t kSdoRequest = 0x600;
inline constexpr std::uint32_t kHeartbeat = 0x700;
}  // namespace cob

enum class NmtCommand : std::uint8_t {
  kStart = 0x01,
  kStop = 0x02,
  kEnterPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};

enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};

struct Nmt {
  NmtCommand command = NmtCommand::kStart;
  std::uint8_t node = 0;  ///< 0 = all nodes
  bool operator==(const Nmt&) const = default;
};

struct Sync {
  std::uint8_t counter = 1;  ///< 1..240 (0x1019)
  bool operator==(const Sync&) const = default;
};

struct Emcy {
  std::uint8_t node = 1;
  std::uint16_t error_code = 0;     ///< 0x603F / CiA 301 error code; 0 = error reset
  std::uint8_t error_register = 0;  ///< 0x1001
  std::array<std::uint8_t, 5> vendor{};
  bool operator==(const Emcy&) const = default;
};

struct Heartbeat {
  std::uint8_t node = 1;  ///< 1..127 (127 = the master)
  NmtState state = NmtState::kBootUp;
  bool operator==(const Heartbeat&) const = default;
};

/// TPDO1, drive -> master on every SYNC.
struct Tpdo1 {
  std::uint8_t node = 1;
  std::uint16_t statusword = 0;  ///< 0x6041
  std::int32_t position = 0;     ///< 0x6064 [increments]
  bool operator==(const Tpdo1&) const = default;
};

/// RPDO1, master -> drive, takes effect at the next SYNC.
struct Rpdo1 {
  std::uint8_t node = 1;
  std::uint16_t controlword = 0;  ///< 0x6040
  std::int16_t target_force = 0;  ///< 0x6071 [per-mille of 0x6076]
  bool operator==(const Rpdo1&) const = default;
};

/// Optional TPDO2 (CAN FD or every n-th SYNC only).
struct Tpdo2 {
  std::uint8_t node = 1;
  std::int32_t velocity = 0;  ///< 0x606C [increments/s]
  std::int16_t force = 0;     ///< 0x6077 [per-mille of 0x6076]
  bool operator==(const Tpdo2&) const = default;
};

enum class SdoKind : std::uint8_t {
  kDownload,     ///< request: write `size` bytes of `value`
  kUpload,       ///< request: read
  kUploadReply,  ///< response: `size` bytes of `value`
  kDownloadAck,  ///< response: write done
  kAbort,        ///< either direction: `value` is the abort code
};

/// One expedited SDO frame; `to_server` tells a request (0x600+n) from a response (0x580+n).
struct Sdo {
  std::uint8_t node = 1;
  bool to_server = true;
  SdoKind kind = SdoKind::kUpload;
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint32_t value = 0;  ///< data (little-endian, zero-padded) or abort code
  std::uint8_t size = 0;    ///< 1..4 bytes for kDownload and kUploadReply, else 0
  bool operator==(const Sdo&) const = default;
};

namespace sdo_abort {
inline constexpr std::uint32_t kBadCommand = 0x05040001;
inline constexpr std::uint32_t kReadOnly = 0x06010002;
inline constexpr std::uint32_t kNoObject = 0x06020000;
inline constexpr std::uint32_t kCannotMap = 0x06040041;       ///< object cannot be mapped to a PDO
inline constexpr std::uint32_t kMappingTooLong = 0x06040042;  ///< mapping exceeds the PDO length
inline constexpr std::uint32_t kLengthMismatch = 0x06070010;
inline constexpr std::uint32_t kLengthTooHigh = 0x06070012;  ///< more data than the object holds
inline constexpr std::uint32_t kLengthTooLow = 0x06070013;   ///< less data than the object holds
inline constexpr std::uint32_t kNoSubindex = 0x06090011;
inline constexpr std::uint32_t kValueRange = 0x06090030;
inline constexpr std::uint32_t kValueTooLow = 0x06090032;
inline constexpr std::uint32_t kWrongState = 0x08000022;
}  // namespace sdo_abort

using Message = std::variant<Nmt, Sync, Emcy, Heartbeat, Tpdo1, Rpdo1, Tpdo2, Sdo>;

}  // namespace stewart::can
