// What a fault bridge did, as JSON: the SYNCs it saw, the frames each way, and how often each
// rule was applied. stewart-faultbridge prints it, and stewart-sil --faults as its "faults".
#pragma once

#include <nlohmann/json.hpp>

#include "stewart/config/config.hpp"
#include "stewart/faultbridge/bridge.hpp"

namespace stewart::faultbridge {

/// {"syncs", "to_plant", "to_controller", "send_failures", "delay_overflow", "rules"} and, with
/// a modelled bus, "bus" (its load over `elapsed_s` [s] of the bridge's time).
nlohmann::ordered_json summary(const config::FaultRules& rules, const BridgeStats& stats,
                               double elapsed_s);

}  // namespace stewart::faultbridge
