#include "stewart/faultbridge/summary.hpp"

namespace stewart::faultbridge {

nlohmann::ordered_json summary(const config::FaultRules& rules, const BridgeStats& st,
                               double elapsed_s) {
  nlohmann::ordered_json applied = nlohmann::ordered_json::array();
  for (std::size_t k = 0; k < rules.rules.size(); ++k) {
    const config::FaultRule& r = rules.rules[k];
    applied.push_back({{"name", r.name},
                       {"action", config::toString(r.action)},
                       {"line", r.line},
                       {"applied", st.applied[k]}});
  }
  nlohmann::ordered_json j = {
      {"syncs", st.syncs},
      {"to_plant", {{"received", st.received[0]}, {"forwarded", st.forwarded[0]}}},
      {"to_controller", {{"received", st.received[1]}, {"forwarded", st.forwarded[1]}}},
      {"send_failures", st.send_failures},
      {"delay_overflow", st.delay_overflow},
      {"rules", applied},
  };
  if (rules.bus_bitrate_bps > 0) {
    j["bus"] = {
        {"bitrate_bps", rules.bus_bitrate_bps},
        {"frames", st.bus_frames},
        {"overflow", st.bus_overflow},
        {"load", elapsed_s > 0 ? static_cast<double>(st.bus_busy_ns) / 1e9 / elapsed_s : 0.0},
        {"wait_max_us", static_cast<double>(st.bus_wait_max_ns) / 1e3},
        {"queue_max", st.bus_queue_max}};
  }
  return j;
}

}  // namespace stewart::faultbridge
