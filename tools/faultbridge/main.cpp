// stewart-faultbridge: the controller on one CAN interface, the plant on another, this process
// between them forwarding every frame both ways and applying a fault rules file. Prints a JSON
// summary at the end: frames each way, each rule's applications, the forwarding latency.
#include <poll.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "stewart/can/socketcan.hpp"
#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"
#include "stewart/config/config.hpp"
#include "stewart/faultbridge/bridge.hpp"
#include "stewart/faultbridge/summary.hpp"
#include "stewart_lcm/fault_injection_t.hpp"

namespace {

using namespace stewart;

std::atomic<int> g_signal{0};
void onSignal(int sig) {
  g_signal.store(sig);
}

struct Options {
  std::string ctrl, plant, rules, url, ready_file;
  double wall_limit_s = 0;  ///< --wall-limit [s], 0: until a signal
  int fifo_priority = 0;    ///< SCHED_FIFO priority, 0: none
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app{
      "Forwards every CAN frame between the controller's interface and the plant's, both "
      "ways, with the faults of RULES.toml (docs/fault-bridge.md) applied; each application "
      "is published on LCM channel FAULT_INJECTION. Without --faults it only forwards. Runs "
      "until SIGINT/SIGTERM or --wall-limit, then prints a JSON summary.",
      "stewart-faultbridge"};
  stewart::cli::conventions(app,
                            "stewart-faultbridge --controller-can vcan0 --plant-can vcan1 "
                            "--faults faults.toml --lcm 'udpm://239.255.76.67:7667?ttl=0'");
  app.add_option("--controller-can", o.ctrl, "the controller's SocketCAN interface")
      ->type_name("IFACE")
      ->required();
  app.add_option("--plant-can", o.plant, "the plant's (or the drives') SocketCAN interface")
      ->type_name("IFACE")
      ->required();
  app.add_option("--faults", o.rules, "fault rules (TOML, docs/fault-bridge.md)")
      ->type_name("RULES");
  app.add_option("--lcm", o.url, "LCM URL for FAULT_INJECTION (udpm:// needs ttl=0)")
      ->check(stewart::cli::kLocalLcmUrl);
  stewart::cli::addWallLimitFlag(app, o.wall_limit_s);
  app.add_option("--ready-file", o.ready_file, "written once both sockets are open");
  app.add_option("--fifo-priority", o.fifo_priority,
                 "SCHED_FIFO priority (0: none). The bridge is the wire: set it above the "
                 "controller's, or a controller woken by the first of two frames preempts it "
                 "before the second (stewart-hil does: controller.fifo_priority + 1)")
      ->check(CLI::Range(0, 99));
  stewart::cli::parse(app, argc, argv);
  if (o.ctrl == o.plant)
    stewart::cli::fail("stewart-faultbridge",
                       "--controller-can and --plant-can must be two interfaces");
  return o;
}

/// Forwarding latency histogram: 1 us bins up to 100 ms, one overflow bin.
struct Latency {
  std::vector<std::uint64_t> bins = std::vector<std::uint64_t>(100'001, 0);
  std::uint64_t n = 0;
  double max_us = 0;
  void add(double us) {
    if (!(us >= 0)) us = 0;
    ++bins[static_cast<std::size_t>(std::min(us, 100'000.0))];
    ++n;
    max_us = std::max(max_us, us);
  }
  double quantile(double q) const {
    if (n == 0) return 0;
    const auto target = static_cast<std::uint64_t>(q * static_cast<double>(n - 1)) + 1;
    std::uint64_t c = 0;
    for (std::size_t i = 0; i < bins.size(); ++i)
      if ((c += bins[i]) >= target) return static_cast<double>(i);
    return max_us;
  }
};

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  const Options o = parse(argc, argv);
  cli::onStopSignals(onSignal, cli::OnStop::kRestartCalls);
  config::FaultRules rules;
  if (!o.rules.empty()) {
    try {
      rules = config::loadFaultRules(o.rules);
    } catch (const config::ConfigError& e) {
      std::fprintf(stderr, "stewart-faultbridge: error: %s\n", e.what());
      return 2;
    }
  }
  std::unique_ptr<can::SocketCanTransport> ctrl, plant;
  for (auto [iface, out] : {std::pair{o.ctrl, &ctrl}, std::pair{o.plant, &plant}}) {
    try {
      can::SocketCanOptions so;
      so.fd = true;
      so.rcvbuf_bytes = 4 << 20;
      so.error_frames = true;
      so.enobufs_wait = std::chrono::milliseconds(5);
      *out = std::make_unique<can::SocketCanTransport>(iface, so);
    } catch (const can::TransportError& e) {
      std::fprintf(stderr, "stewart-faultbridge: error: cannot open CAN interface '%s': %s\n",
                   iface.c_str(), e.what());
      return 2;
    }
  }
  if (o.fifo_priority > 0) {
    const sched_param sp{o.fifo_priority};
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
      std::fprintf(stderr,
                   "stewart-faultbridge: notice: SCHED_FIFO %d not permitted (%s); forwarding at "
                   "normal priority, so the nodes can delay the wire\n",
                   o.fifo_priority, std::strerror(errno));
  }
  std::unique_ptr<lcm::LCM> lc;
  if (!o.url.empty()) {
    lc = std::make_unique<lcm::LCM>(o.url);
    if (!lc->good()) {
      std::fprintf(stderr, "stewart-faultbridge: error: cannot open LCM at '%s'\n", o.url.c_str());
      return 2;
    }
  }
  std::int64_t seq = 0;
  faultbridge::Bridge bridge(rules, *ctrl, *plant, [&](const faultbridge::Injection& in) {
    if (!lc) return;
    const config::FaultRule& r = rules.rules[static_cast<std::size_t>(in.rule)];
    stewart_lcm::fault_injection_t m{};
    m.utime = in.t_ns / 1000;
    m.seq = seq++;
    m.rule = in.rule;
    m.name = r.name;
    m.action = config::toString(r.action);
    m.to_plant = in.to_plant ? 1 : 0;
    m.cob_id = static_cast<std::int32_t>(in.cob_id);
    m.sync = in.sync;
    lc->publish("FAULT_INJECTION", &m);
  });
  if (!o.ready_file.empty()) {
    if (std::FILE* f = std::fopen(o.ready_file.c_str(), "w")) {
      std::fprintf(f, "%s %s\n", o.ctrl.c_str(), o.plant.c_str());
      std::fclose(f);
    }
  }
  std::fprintf(stderr, "stewart-faultbridge: %s <-> %s, %zu rule(s)%s\n", o.ctrl.c_str(),
               o.plant.c_str(), rules.rules.size(),
               o.rules.empty() ? "" : (" from " + o.rules).c_str());
  Latency lat;
  const std::int64_t t_start = cli::clockNs(CLOCK_MONOTONIC);
  const std::int64_t t_end =
      o.wall_limit_s > 0
          ? cli::clockNs(CLOCK_MONOTONIC) + static_cast<std::int64_t>(o.wall_limit_s * 1e9)
          : std::numeric_limits<std::int64_t>::max();
  std::array<pollfd, 2> fds{pollfd{ctrl->fd(), POLLIN, 0}, pollfd{plant->fd(), POLLIN, 0}};
  can::Frame f;
  while (g_signal.load() == 0) {
    const std::int64_t now = cli::clockNs(CLOCK_MONOTONIC);
    if (now >= t_end) break;
    const std::int64_t next = std::min(bridge.nextDeadline(), t_end);
    // To the nanosecond: the modelled bus ends a frame every 65-135 us at 1 Mbit/s.
    const std::int64_t wait_ns = std::clamp<std::int64_t>(next - now, 0, 100'000'000);
    const timespec timeout{static_cast<time_t>(wait_ns / 1'000'000'000),
                           static_cast<long>(wait_ns % 1'000'000'000)};
    const int rc = ::ppoll(fds.data(), fds.size(), &timeout, nullptr);
    if (rc < 0 && errno != EINTR) {
      std::perror("stewart-faultbridge: error: poll");
      return 1;
    }
    for (int s = 0; s < 2; ++s) {
      can::Transport& in = s == 0 ? static_cast<can::Transport&>(*ctrl) : *plant;
      while (in.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
        bridge.onFrame(s == 0 ? faultbridge::Side::kController : faultbridge::Side::kPlant, f,
                       cli::clockNs(CLOCK_MONOTONIC));
        if (f.timestamp_ns > 0)
          lat.add(static_cast<double>(cli::clockNs(CLOCK_REALTIME) - f.timestamp_ns) / 1e3);
      }
    }
    bridge.poll(cli::clockNs(CLOCK_MONOTONIC));
  }
  const auto cs = ctrl->stats(), ps = plant->stats();
  const double elapsed_s = static_cast<double>(cli::clockNs(CLOCK_MONOTONIC) - t_start) / 1e9;
  const nlohmann::ordered_json what = faultbridge::summary(rules, bridge.stats(), elapsed_s);
  // The interfaces and the forwarding latency first, then what the bridge did (the same keys
  // as stewart-sil --faults), between them what only sockets have.
  nlohmann::ordered_json j = {{"controller", o.ctrl}, {"plant", o.plant}};
  for (const auto& [key, value] : what.items()) {
    j[key] = value;
    if (key == "delay_overflow") {
      j["network_down"] = cs.network_down + ps.network_down;
      j["kernel_drops"] = cs.kernel_drops + ps.kernel_drops;
      j["latency_us"] = {{"n", lat.n},
                         {"p50", lat.quantile(0.5)},
                         {"p99", lat.quantile(0.99)},
                         {"max", lat.max_us}};
    }
  }
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) << '\n';
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError, stewart::can::TransportError>(
      "stewart-faultbridge", [&] { return mainBody(argc, argv); });
}
