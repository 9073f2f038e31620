// A stall of the whole rig as the command lines give it (`--stall AT_S:PERIODS[:NODES[:WHEN]]`,
// docs/stalls.md): when it begins, how many grid points it loses, whose TPDO1s come late.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace stewart::sil {

struct StallSpec {
  double at_s = -1.0;           ///< run time of the cycle after which the stall begins [s]
  int periods = 0;              ///< grid points lost, 0..1000
  std::uint8_t late_nodes = 0;  ///< bit n-1: node n's TPDO1 late in the cycle after the stall
  bool across_sync = false;     ///< WHEN = after-sync (SilRig::stall)
};

/// `text` as AT_S:PERIODS[:NODES[:after-sync]], e.g. "1.7:3:3456"; nullopt with `why` (what is
/// wrong and the expected form) when it is not one.
std::optional<StallSpec> parseStall(const std::string& text, std::string& why);

}  // namespace stewart::sil
