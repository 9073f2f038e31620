// The object dictionary of one emulated drive: the objects of can_protocol/drive.eds with their
// types, access and defaults, and the value checks an SDO download must pass. Fixed storage.
#pragma once

#include <array>
#include <cstdint>
#include <span>

namespace stewart::drive {

enum class Access : std::uint8_t { kRo, kRw, kRww };  ///< rww: writable and RPDO-mappable

struct OdEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t size = 0;  ///< bytes: 1, 2 or 4
  bool is_signed = false;
  Access access = Access::kRo;
  bool pdo_mappable = false;
  std::uint32_t default_value = 0;  ///< $NODEID already added
  const char* name = "";
  std::uint32_t value = 0;  ///< raw little-endian value, zero-extended
};

/// Indices of the objects the drive uses (can_protocol/spec.md).
namespace obj {
inline constexpr std::uint16_t kDeviceType = 0x1000, kErrorRegister = 0x1001;
inline constexpr std::uint16_t kCyclePeriod = 0x1006, kConsumerHeartbeat = 0x1016;
inline constexpr std::uint16_t kProducerHeartbeat = 0x1017, kSyncOverflow = 0x1019;
// PDO k (0..3) has its records at base + k: 0x1400.. (RPDO communication), 0x1600.. (RPDO
// mapping), 0x1800.. (TPDO communication), 0x1A00.. (TPDO mapping).
inline constexpr std::uint16_t kRpdoComm = 0x1400, kRpdoMap = 0x1600;
inline constexpr std::uint16_t kTpdoComm = 0x1800, kTpdoMap = 0x1A00;
inline constexpr std::uint16_t kAbortConnection = 0x6007, kErrorCode = 0x603F;
inline constexpr std::uint16_t kControlword = 0x6040, kStatusword = 0x6041;
inline constexpr std::uint16_t kMode = 0x6060, kModeDisplay = 0x6061;
inline constexpr std::uint16_t kPosition = 0x6064, kVelocity = 0x606C;
inline constexpr std::uint16_t kTargetForce = 0x6071, kMaxForce = 0x6072;
inline constexpr std::uint16_t kRatedForce = 0x6076, kForceActual = 0x6077;
inline constexpr std::uint16_t kPositionLimit = 0x607D;
inline constexpr std::uint16_t kQuickStopOption = 0x605A, kFaultReactionOption = 0x605E;
inline constexpr std::uint16_t kQuickStopDeceleration = 0x6085;
inline constexpr std::uint16_t kIdentity = 0x1018, kEncoderResolution = 0x608F;
inline constexpr std::uint16_t kSupportedDriveModes = 0x6502;
inline constexpr std::uint8_t kModeCst = 10;  ///< cyclic synchronous torque (force)
inline constexpr std::uint32_t kDeviceTypeValue = 0x00020192;
/// 0x1018: vendor-ID 0 (none assigned: an emulation), product 1, revision 1, and a serial
/// number 0x53480000 + node ID ("SH").
inline constexpr std::uint32_t kVendorId = 0, kProductCode = 1, kRevision = 1;
inline constexpr std::uint32_t kSerialBase = 0x53480000;
/// 0x6502: bit 9, cyclic synchronous torque, the only mode this drive has.
inline constexpr std::uint32_t kSupportedModes = 1u << 9;
}  // namespace obj

inline constexpr int kMaxMapped = 4;  ///< mapped objects per PDO (sub 1..4 of 0x16xx / 0x1Axx)
inline constexpr int kPdos = 4;       ///< RPDO1-4 and TPDO1-4 (the predefined connection set)
/// COB-ID bit 31: the PDO is not valid (CiA 301).
inline constexpr std::uint32_t kPdoInvalid = 0x80000000u;

class ObjectDictionary {
 public:
  static constexpr std::size_t kEntries = 120;

  explicit ObjectDictionary(std::uint8_t node);

  /// nullptr if the object or subindex does not exist (a hash of index and subindex into a
  /// fixed open-addressing table; the entries themselves stay sorted for entries()).
  OdEntry* find(std::uint16_t index, std::uint8_t sub);
  const OdEntry* find(std::uint16_t index, std::uint8_t sub) const;
  bool hasIndex(std::uint16_t index) const;

  std::uint32_t get(std::uint16_t index, std::uint8_t sub = 0) const;
  /// Sign-extended value of a signed object.
  std::int32_t getSigned(std::uint16_t index, std::uint8_t sub = 0) const;
  /// Sets a value without access checks (the drive's own updates). The object must exist.
  void set(std::uint16_t index, std::uint8_t sub, std::uint32_t value);

  /// Changes an object's power-on value (a drive's stored parameter, e.g. its encoder).
  void setDefault(std::uint16_t index, std::uint8_t sub, std::uint32_t value);
  /// Communication objects 0x1000..0x1FFF back to their defaults (NMT reset communication).
  void resetCommunication();
  /// Every object back to its default (NMT reset node).
  void resetAll();

  std::span<const OdEntry> entries() const { return {entries_.data(), count_}; }
  std::uint8_t node() const { return node_; }

 private:
  static constexpr std::size_t kSlots = 256;  ///< > 2 kEntries: short probe runs
  static std::size_t slotOf(std::uint16_t index, std::uint8_t sub);
  std::array<OdEntry, kEntries> entries_{};
  std::size_t count_ = 0;
  std::array<std::uint8_t, kSlots> slots_{};  ///< entry position + 1; 0: empty
  std::uint8_t node_;
};

}  // namespace stewart::drive
