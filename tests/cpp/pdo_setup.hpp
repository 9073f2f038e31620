// The rig's PDO configuration as the SDO downloads of the CiA 301 procedure (what the master's
// plan writes, can_protocol/spec.md "Boot sequence"), for tests that play the master by hand
// against drives that power on with the predefined connection set.
#pragma once

#include <cstdint>
#include <vector>

namespace stewart::test {

struct PdoWrite {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint32_t value;
  std::uint8_t size;  ///< bytes
};

/// RPDO1 controlword + target force, TPDO1 statusword + position, both synchronous (type 1);
/// RPDO2-4 and TPDO2-4 invalid.
inline std::vector<PdoWrite> rigPdoWrites(std::uint8_t node) {
  constexpr std::uint32_t kInvalid = 0x80000000u;
  std::vector<PdoWrite> w;
  struct Pdo {
    std::uint16_t comm;
    std::uint32_t cob, first, second;
  };
  for (const Pdo p :
       {Pdo{0x1400, 0x200, 0x60400010, 0x60710010}, Pdo{0x1800, 0x180, 0x60410010, 0x60640020}}) {
    const auto map = static_cast<std::uint16_t>(p.comm + 0x200);
    w.push_back({p.comm, 1, kInvalid | (p.cob + node), 4});
    w.push_back({p.comm, 2, 1, 1});
    w.push_back({map, 0, 0, 1});
    w.push_back({map, 1, p.first, 4});
    w.push_back({map, 2, p.second, 4});
    w.push_back({map, 0, 2, 1});
    w.push_back({p.comm, 1, p.cob + node, 4});
  }
  for (std::uint16_t k = 1; k < 4; ++k) {
    w.push_back(
        {static_cast<std::uint16_t>(0x1400 + k), 1, kInvalid | (0x200u + 0x100u * k + node), 4});
    w.push_back(
        {static_cast<std::uint16_t>(0x1800 + k), 1, kInvalid | (0x180u + 0x100u * k + node), 4});
  }
  return w;
}

}  // namespace stewart::test
