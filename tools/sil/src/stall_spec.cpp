#include "stewart/sil/stall_spec.hpp"

#include <cstdlib>

namespace stewart::sil {

std::optional<StallSpec> parseStall(const std::string& text, std::string& why) {
  StallSpec st;
  const auto bad = [&](const std::string& what) {
    why = "'" + text + "': " + what +
          " (expected AT_S:PERIODS[:NODES[:after-sync]], e.g. 1.7:3:3456)";
    return std::nullopt;
  };
  const std::size_t a = text.find(':');
  if (a == std::string::npos) return bad("no PERIODS");
  const std::size_t b = text.find(':', a + 1);
  char* end = nullptr;
  const std::string at = text.substr(0, a);
  st.at_s = std::strtod(at.c_str(), &end);
  if (at.empty() || *end != '\0' || !(st.at_s >= 0.0)) return bad("AT_S must be a time >= 0 s");
  const std::string n = text.substr(a + 1, b == std::string::npos ? std::string::npos : b - a - 1);
  const long periods = std::strtol(n.c_str(), &end, 10);
  if (n.empty() || *end != '\0' || periods < 0 || periods > 1000)
    return bad("PERIODS must be an integer 0..1000");
  st.periods = static_cast<int>(periods);
  if (b != std::string::npos) {
    const std::size_t w = text.find(':', b + 1);  // before WHEN
    const std::string nodes =
        text.substr(b + 1, w == std::string::npos ? std::string::npos : w - b - 1);
    if (w != std::string::npos) {
      if (text.substr(w + 1) != "after-sync") return bad("WHEN must be after-sync");
      st.across_sync = true;
    }
    if (nodes.empty()) return bad("NODES is empty");
    for (char c : nodes) {
      if (c < '1' || c > '6') return bad(std::string("node '") + c + "' is not 1..6");
      st.late_nodes |= static_cast<std::uint8_t>(1u << (c - '1'));
    }
  }
  return st;
}

}  // namespace stewart::sil
