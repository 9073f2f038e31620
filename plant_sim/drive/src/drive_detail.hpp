// The emulated drive's internal helpers, shared by its service files (drive*.cpp): the
// error-register bits, PDO index ranges, CiA 301's reserved CAN-IDs.
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>

#include "stewart/can/codec.hpp"
#include "stewart/drive/drive.hpp"

namespace stewart::drive {
namespace detail {

using can::NmtState;
namespace abort = can::sdo_abort;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::uint8_t kRegGeneric = 0x01, kRegCommunication = 0x10, kRegProfile = 0x20;
constexpr std::uint8_t kRegManufacturer = 0x80;
constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

inline bool inRange(std::uint16_t i, std::uint16_t base) {
  return i >= base && i < base + kPdos;
}
inline bool isPdoComm(std::uint16_t i) {
  return inRange(i, obj::kRpdoComm) || inRange(i, obj::kTpdoComm);
}
inline bool isPdoMap(std::uint16_t i) {
  return inRange(i, obj::kRpdoMap) || inRange(i, obj::kTpdoMap);
}
inline std::uint16_t at(std::uint16_t base, int k) {
  return static_cast<std::uint16_t>(base + k);
}
/// CAN-IDs CiA 301 reserves for NMT, SYNC, EMCY, TIME, SDO, heartbeat and LSS: never a PDO's.
inline bool restrictedCanId(std::uint32_t id) {
  return id <= 0x7F || (id >= 0x101 && id <= 0x180) || (id >= 0x581 && id <= 0x5FF) ||
         (id >= 0x601 && id <= 0x67F) || (id >= 0x6E0 && id <= 0x6FF) || id >= 0x701;
}
inline bool sameFrame(const can::Frame& a, const can::Frame& b) {
  return a.id == b.id && a.len == b.len &&
         std::equal(a.data.begin(), a.data.begin() + a.len, b.data.begin());
}

}  // namespace detail

}  // namespace stewart::drive
