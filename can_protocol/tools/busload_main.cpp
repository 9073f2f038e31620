// stewart-busload: the worst-case bus load of the rig's cycle as JSON (stewart-hil busload).
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "stewart/can/busload.hpp"
#include "stewart/cli/cli.hpp"

int main(int argc, char** argv) {
  using stewart::cli::kNonNegative;
  stewart::can::BusLoadInput in;
  double ceiling_percent = 70.0, heartbeat_ms = in.heartbeat_period_s * 1000.0;
  CLI::App app{"The worst-case bus load of the rig's cycle (spec.md), as JSON.", "stewart-busload"};
  stewart::cli::conventions(app, "stewart-busload --rate 500 --bitrate 1000000 --ceiling 70");
  app.add_option("--drive-count", in.drives, "number of drives")->capture_default_str();
  app.add_option("--rate", in.rate_hz, "cycle rate [Hz]")
      ->check(kNonNegative)
      ->capture_default_str();
  app.add_option("--bitrate", in.nominal_bps, "nominal bit rate [bit/s]")
      ->check(kNonNegative)
      ->capture_default_str();
  app.add_flag("--fd", in.fd, "PDOs as CAN FD frames");
  app.add_option("--data-bitrate", in.data_bps, "CAN FD data bit rate [bit/s]")
      ->check(kNonNegative)
      ->capture_default_str();
  app.add_flag("--tpdo2", in.tpdo2, "add TPDO2 (velocity, force)");
  app.add_option("--tpdo2-every", in.tpdo2_every, "TPDO2 every N SYNCs")->capture_default_str();
  app.add_option("--heartbeat-ms", heartbeat_ms, "heartbeat period [ms]")
      ->check(kNonNegative)
      ->capture_default_str();
  app.add_option("--ceiling", ceiling_percent, "load ceiling [%]")
      ->check(kNonNegative)
      ->capture_default_str();
  stewart::cli::parse(app, argc, argv);
  in.heartbeat_period_s = heartbeat_ms / 1000.0;
  return stewart::cli::guarded<std::invalid_argument>("stewart-busload", [&] {
    const auto b = stewart::can::busLoad(in);
    const nlohmann::ordered_json j = {
        {"drives", in.drives},
        {"rate_hz", in.rate_hz},
        {"fd", in.fd},
        {"nominal_bps", in.nominal_bps},
        {"data_bps", in.data_bps},
        {"tpdo2", in.tpdo2},
        {"tpdo2_every", in.tpdo2_every},
        {"sync_us", b.sync_s * 1e6},
        {"rpdo1_us", b.rpdo1_s * 1e6},
        {"tpdo1_us", b.tpdo1_s * 1e6},
        {"tpdo2_us", b.tpdo2_s * 1e6},
        {"heartbeat_us", b.heartbeat_s * 1e6},
        {"cycle_us", b.cycle_s * 1e6},
        {"cycle_bits", b.cycle_bits},
        {"load_percent", 100 * b.load},
        {"heartbeat_load_percent", 100 * b.heartbeat_load},
        {"ceiling_percent", ceiling_percent},
        {"fits", b.load * 100 <= ceiling_percent},
        {"max_rate_hz", b.maxRateHz(ceiling_percent / 100)},
        {"summary", stewart::can::describe(in, b)},
    };
    std::cout << j.dump() << '\n';
    return 0;
  });
}
