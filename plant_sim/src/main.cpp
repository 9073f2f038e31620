// stewart-plant: the platform as six CiA 402 drives on SocketCAN. One thread: receive a frame
// (or wait for the next timer), hand it to the plant, run the drives' timers and the realtime
// physics, release bus-timed frames, publish the truth on LCM after each SYNC.
#include <sys/prctl.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "stewart/can/socketcan.hpp"
#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"
#include "stewart/config/config.hpp"
#include "stewart/plant/bus_timing.hpp"
#include "stewart/plant/loop_stats.hpp"
#include "stewart/plant/plant.hpp"
#include "stewart_lcm/plant_truth_t.hpp"

namespace {

using namespace stewart;

volatile std::sig_atomic_t g_stop = 0;
void onSignal(int) {
  g_stop = 1;
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC [ns], from the tightest of 8 MONOTONIC-REALTIME-
/// MONOTONIC reads. A clock read in the TCG guest can wait milliseconds (its clocksource is an
/// emulated device): aging each frame's stamp by a REALTIME read of its own made a SYNC's
/// arrival up to 2.63 ms earlier than the controller's send whenever that read came late
/// (docs/plant.md, "LCM"). The offset itself moves only where the clock is set.
std::int64_t realtimeOffsetNs() {
  std::int64_t best_gap = INT64_MAX, offset = 0;
  for (int k = 0; k < 8; ++k) {
    const std::int64_t m0 = cli::monotonicNs();
    const std::int64_t rt = cli::clockNs(CLOCK_REALTIME);
    const std::int64_t m1 = cli::monotonicNs();
    if (m1 - m0 < best_gap) {
      best_gap = m1 - m0;
      offset = rt - (m0 + m1) / 2;
    }
  }
  return offset;
}

/// When a received frame was on the bus, on CLOCK_MONOTONIC: its kernel receive time
/// (SO_TIMESTAMPNS, CLOCK_REALTIME) less the clocks' offset (`realtime_offset_ns`); `read_ns`
/// where the frame has none or the result is not within the second before it (a clock step
/// since the offset was read). Never later than `read_ns`.
std::int64_t arrivalNs(const can::Frame& f, std::int64_t read_ns, std::int64_t realtime_offset_ns) {
  if (f.timestamp_ns <= 0) return read_ns;
  const std::int64_t age_ns = read_ns - (f.timestamp_ns - realtime_offset_ns);
  return age_ns >= -1'000'000 && age_ns < 1'000'000'000
             ? read_ns - std::max<std::int64_t>(age_ns, 0)
             : read_ns;
}

struct Options {
  std::string can, config = config::shippedConfigFile("rig.toml").string(), mode, scenario, lcm;
  bool bus_timing = false, dump_od = false;
  double wall_limit_s = 0;       ///< --wall-limit [s], 0: until a signal
  std::vector<std::string> set;  ///< --set section.key=value
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app{
      "Emulates the six drives (nodes 1..6) of the rig on IFACE and integrates the "
      "platform's dynamics; runs until SIGINT/SIGTERM or --wall-limit seconds of wall "
      "time, then prints a JSON summary on stdout. Flags override the rig file ([plant], "
      "docs/config.md).",
      "stewart-plant"};
  stewart::cli::conventions(
      app, "stewart-plant --can vcan0 --clock lockstep --scenario config/scenarios/z_step.toml");
  stewart::cli::addCanFlag(app, o.can, "(default: the rig file's bus.interface)");
  app.add_option("--config", o.config, "rig file (docs/config.md)")->capture_default_str();
  app.add_option("--clock", o.mode,
                 "realtime, or lockstep: exactly one period 0x1006 of physics per SYNC "
                 "(default: the rig file's plant.mode)")
      ->check(CLI::IsMember({"realtime", "lockstep"}));
  app.add_flag("--bus-timing", o.bus_timing,
               "every frame the drives send waits for its worst-case bit time, serialized");
  app.add_option("--scenario", o.scenario,
                 "plant scenario: timed disturbances and faults (docs/plant.md)");
  app.add_option("--lcm", o.lcm, "plant truth on channel PLANT_TRUTH (udpm:// needs ttl=0)")
      ->check(stewart::cli::kLocalLcmUrl);
  stewart::cli::addWallLimitFlag(app, o.wall_limit_s);
  stewart::cli::addSetFlag(app, o.set);
  app.add_flag("--dump-od", o.dump_od,
               "the object dictionary of node 1 as JSON (for the EDS cross-check), no CAN");
  stewart::cli::parse(app, argc, argv);
  return o;
}

const char* accessName(drive::Access a) {
  return a == drive::Access::kRo ? "ro" : a == drive::Access::kRw ? "rw" : "rww";
}

int dumpOd() {
  const drive::ObjectDictionary od(1);
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (const auto& e : od.entries())
    out.push_back({{"index", e.index},
                   {"sub", e.sub},
                   {"size", e.size},
                   {"signed", e.is_signed},
                   {"access", accessName(e.access)},
                   {"pdo_mappable", e.pdo_mappable},
                   {"default", e.default_value},
                   {"name", e.name}});
  std::cout << out.dump(2) << '\n';
  return 0;
}

void publish(lcm::LCM& lc, plant::Plant& p, std::int64_t seq) {
  const plant::Truth t = p.truth();
  stewart_lcm::plant_truth_t m{};
  m.utime = cli::monotonicNs() / 1000;
  m.seq = seq;
  m.t_s = t.t_s;
  m.sync_utime = t.sync_arrival_ns / 1000;
  for (int i = 0; i < 6; ++i) {
    m.pose_m_rad[i] = t.pose(i);
    m.twist[i] = t.twist(i);
    m.leg_length_m[i] = t.L(i);
    m.leg_velocity_m_s[i] = t.Ldot(i);
    m.force_applied_n[i] = t.force_N(i);
    m.drive_state[i] = static_cast<std::int8_t>(t.drive_state[static_cast<std::size_t>(i)]);
    m.brake_state[i] = static_cast<std::int8_t>(t.brake[static_cast<std::size_t>(i)]);
    m.brake_force_n[i] = t.brake_force_N(i);
  }
  m.lag_s = t.lag_s;
  m.slipped_s = t.slipped_s;
  m.kinetic_j = t.kinetic_J;
  m.potential_j = t.potential_J;
  lc.publish("PLANT_TRUTH", &m);
}

void summary(const Options& o, const config::RigConfig& rig, plant::Plant& p,
             const can::TransportStats& ts, const plant::BusTimedTransport* timed,
             std::int64_t published, const plant::LoopStats& loop) {
  const auto& s = p.stats();
  nlohmann::ordered_json j = {
      {"mode", config::toString(rig.plant.mode)},
      {"bus_timing", o.bus_timing},
      {"released", p.released()},
      {"t_s", p.time()},
      {"syncs", s.syncs},
      {"substeps", s.substeps},
      {"events_applied", s.events_applied},
      {"cycle_mismatch", s.cycle_mismatch},
      {"realtime_lag_max_s", s.realtime_lag_max_s},
      {"timers_caught_up", s.timers_caught_up},
      {"pass_substeps", p.passSubsteps()},
      {"max_lag_s", p.maxLagS()},
      {"passes_behind", s.passes_behind},
      {"syncs_sampled_behind", s.syncs_sampled_behind},
      {"sync_sample_lag_max_s", s.sync_sample_lag_max_s},
      {"realtime_slips", s.realtime_slips},
      {"realtime_slipped_s", s.realtime_slipped_s},
      {"overrun_episodes", s.overrun_episodes},
      {"sync_read_delay_max_s", s.sync_read_delay_max_s},
      {"sync_read_delay_mean_s",
       s.syncs ? s.sync_read_delay_sum_s / static_cast<double>(s.syncs) : 0.0},
      {"lcm_published", published},
      {"brake_closings", s.brake_closings},
      {"brake_slips", s.brake_slips},
      {"brake_slip_max_m", s.brake_slip_max_m},
      {"stop_saturations", s.stop_saturations},
      {"stop_excursion_max_m", s.stop_excursion_max_m},
      {"brake_hold_drift_max_m", s.brake_hold_drift_max_m},
      {"brake_close_speed_max_m_per_s", s.brake_close_speed_max_m_per_s},
      {"sent", ts.sent},
      {"received", ts.received},
      {"kernel_drops", ts.kernel_drops},
      {"error_frames", ts.error_frames},
  };
  {
    // How long a pass of the loop kept the drives away from the bus, and what ran in the
    // longest (docs/plant.md, "The bus stays live whatever the physics costs").
    const auto ms = [](std::int64_t ns) { return static_cast<double>(ns) / 1e6; };
    const plant::PassParts& m = loop.maxParts();
    j["loop"] = {{"passes", loop.passes()},
                 {"busy_p50_ms", ms(loop.quantileNs(0.5))},
                 {"busy_p99_ms", ms(loop.quantileNs(0.99))},
                 {"busy_max_ms", ms(loop.maxNs())},
                 {"max_pass",
                  {{"frames", m.frames},
                   {"syncs", m.syncs},
                   {"substeps", m.substeps},
                   {"physics_ms", m.physics_s * 1e3},
                   {"frames_ms", ms(m.frames_ns)},
                   {"poll_ms", ms(m.poll_ns)},
                   {"publish_ms", ms(m.publish_ns)},
                   {"release_ms", ms(m.release_ns)}}}};
  }
  if (timed) {
    const auto& b = timed->timingStats();
    j["bus_timing_late_p50_us"] = b.lateQuantileUs(0.5);
    j["bus_timing_late_p71_us"] = b.lateQuantileUs(0.7071);
    j["bus_timing_late_p99_us"] = b.lateQuantileUs(0.99);
    // The whole histogram, [upper edge us, frames] of each non-empty 1 us bucket (the last holds
    // the rest): a test derives the quantile its bound needs from it.
    nlohmann::ordered_json hist = nlohmann::ordered_json::array();
    for (std::size_t k = 0; k < b.late_us_histogram.size(); ++k) {
      if (b.late_us_histogram[k] > 0) hist.push_back({k + 1, b.late_us_histogram[k]});
    }
    j["bus_timing_late_histogram_us"] = hist;
    j["bus_timing_frames"] = b.frames;
    j["bus_timing_late_max_us"] = static_cast<double>(b.late_max_ns) / 1e3;
    j["bus_timing_late_mean_us"] =
        b.frames ? b.late_sum_ns / 1e3 / static_cast<double>(b.frames) : 0.0;
    j["bus_timing_overflow"] = b.overflow;
  }
  nlohmann::ordered_json drives = nlohmann::ordered_json::array();
  for (int n = 1; n <= 6; ++n) {
    const auto& d = p.drive(n);
    const auto& c = d.counters();
    drives.push_back({{"node", n},
                      {"nmt", static_cast<unsigned>(d.nmtState())},
                      {"state", can::cia402::toString(d.powerState())},
                      {"syncs", c.syncs},
                      {"tpdos", c.tpdos_sent},
                      {"rpdos", c.rpdos_received},
                      {"sdo_requests", c.sdo_requests},
                      {"sdo_aborts", c.sdo_aborts},
                      {"emcys", c.emcys_sent},
                      {"heartbeats", c.heartbeats_sent},
                      {"sync_timeouts", c.sync_timeouts},
                      {"rpdo_timeouts", c.rpdo_timeouts},
                      {"heartbeat_timeouts", c.heartbeat_timeouts},
                      {"send_failures", c.send_failures},
                      {"rated_force_mN", d.od().get(drive::obj::kRatedForce)},
                      {"cycle_period_us", d.cyclePeriodNs() / 1000}});
  }
  j["drives"] = drives;
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
            << std::endl;
}

int run(const Options& o) {
  if (o.dump_od) return dumpOd();
  config::RigConfig rig = config::loadRigConfig(o.config, config::parseOverrides(o.set));
  for (const auto& w : rig.warnings)
    std::fprintf(stderr, "stewart-plant: warning: %s\n", w.c_str());
  if (!o.mode.empty())
    rig.plant.mode =
        o.mode == "lockstep" ? config::PlantMode::kLockstep : config::PlantMode::kRealtime;
  if (o.bus_timing) rig.plant.bus_timing = true;
  const std::string iface = o.can.empty() ? rig.bus.interface : o.can;
  const config::Scenario scenario =
      o.scenario.empty() ? config::Scenario{} : config::loadScenario(o.scenario);

  std::unique_ptr<lcm::LCM> lc;
  if (!o.lcm.empty()) {
    lc = std::make_unique<lcm::LCM>(o.lcm);
    if (!lc->good()) {
      std::fprintf(stderr,
                   "stewart-plant: error: cannot open LCM at '%s' (is there a multicast "
                   "route? tools/vm/hil-env.sh adds one on lo)\n",
                   o.lcm.c_str());
      return 2;
    }
  }

  can::SocketCanOptions so;
  so.fd = rig.bus.kind == config::BusKind::kFd;
  so.rcvbuf_bytes = 1 << 20;
  can::SocketCanTransport bus(iface, so);
  std::optional<plant::BusTimedTransport> timed;
  if (rig.plant.bus_timing) timed.emplace(bus, rig.bus, &cli::monotonicNs);
  can::Transport& tx = timed ? static_cast<can::Transport&>(*timed) : bus;

  prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);  // ns-accurate sleeps for the bus timing
  cli::onStopSignals(onSignal, cli::OnStop::kInterruptCalls);

  const bool lockstep = rig.plant.mode == config::PlantMode::kLockstep;
  plant::Plant p(rig, scenario, lockstep, tx);
  const std::int64_t t0 = cli::monotonicNs();
  if (timed) timed->setNow(t0);
  p.powerOn(t0);
  if (timed) timed->pump(cli::monotonicNs());
  std::fprintf(stderr, "stewart-plant: 6 drives on %s (%s%s), config %s%s%s\n", iface.c_str(),
               config::toString(rig.plant.mode), rig.plant.bus_timing ? ", bus timing" : "",
               o.config.c_str(), o.scenario.empty() ? "" : ", scenario ", o.scenario.c_str());
  const std::int64_t end_ns =
      o.wall_limit_s > 0 ? t0 + static_cast<std::int64_t>(o.wall_limit_s * 1e9) : INT64_MAX;
  constexpr std::int64_t kMaxWaitNs = 1'000'000;  // wake at least every 1 ms (signals)
  constexpr std::int64_t kSpinNs = 300'000;       // busy-wait the last 300 us of a release
  constexpr int kDrainMax = 64;                   // frames read at most before the timers
  std::int64_t published = 0;
  // One truth sample per SYNC: a SYNC read while the last one's sample is still unpublished
  // (the frames queued while the plant was away; in lockstep the controller sends the next SYNC
  // as soon as the TPDOs are in) has that sample published first, as it stood after its own
  // SYNC. Published once per pass instead, two or three cycles would become one sample (in the
  // guest a few times in 150 lockstep cycles), and a sample missing just before a reaction
  // would move its measured start a period back.
  // The clocks' offset, read again once a second (a clock set while the plant runs).
  std::int64_t rt_offset_ns = realtimeOffsetNs(), rt_offset_read_ns = cli::monotonicNs();
  const auto handle = [&](const can::Frame& fr, std::int64_t t_ns) {
    if (t_ns - rt_offset_read_ns > 1'000'000'000) {
      rt_offset_ns = realtimeOffsetNs();
      rt_offset_read_ns = t_ns;
    }
    const std::int64_t arrival_ns = arrivalNs(fr, t_ns, rt_offset_ns);
    if (lc && fr.id == can::cob::kSync && !fr.extended && !fr.rtr && p.takeCycle())
      publish(*lc, p, published++);
    p.onFrame(fr, t_ns, arrival_ns);
  };
  can::Frame f;
  // A pass runs from a wait's return to the next wait: the time the drives were away from the
  // bus. Its parts are timed to say what ran in the longest.
  plant::LoopStats loop;
  plant::PassParts parts;
  std::int64_t pass_start_ns = cli::monotonicNs();
  std::uint64_t pass_substeps0 = p.stats().substeps;
  double pass_t0_s = p.time();
  // Each part of a pass ends where the next begins: one clock read per part (a read can be
  // slow in the guest).
  std::int64_t lap_ns = pass_start_ns;
  const auto lap = [&lap_ns](std::int64_t& sum_ns) {
    const std::int64_t t = cli::monotonicNs();
    sum_ns += t - lap_ns;
    lap_ns = t;
  };
  while (!g_stop) {
    std::int64_t now = cli::monotonicNs();
    if (now >= end_ns) break;
    if (timed) {
      // Busy-wait for a release that is close: a sleep would wake up too late in a guest.
      lap_ns = now;
      while (timed->nextRelease() - now < kSpinNs && timed->nextRelease() > now)
        now = cli::monotonicNs();
      timed->pump(now);
      lap(parts.release_ns);
    }
    std::int64_t deadline = std::min(p.nextDeadline(), end_ns);
    if (timed) deadline = std::min(deadline, timed->nextRelease() - kSpinNs);
    parts.substeps = p.stats().substeps - pass_substeps0;
    parts.physics_s = p.time() - pass_t0_s;
    now = cli::monotonicNs();
    loop.record(now - pass_start_ns, parts);
    const std::int64_t wait = std::clamp<std::int64_t>(deadline - now, 0, kMaxWaitNs);
    can::ReceiveStatus st = bus.receive(f, std::chrono::nanoseconds(wait));
    now = cli::monotonicNs();
    pass_start_ns = lap_ns = now;
    parts = {};
    pass_substeps0 = p.stats().substeps;
    pass_t0_s = p.time();
    if (st == can::ReceiveStatus::kNetworkDown) {
      std::fprintf(stderr, "stewart-plant: error: %s went down\n", iface.c_str());
      summary(o, rig, p, bus.stats(), timed ? &*timed : nullptr, published, loop);
      return 1;
    }
    if (timed) timed->setNow(now);
    const std::uint64_t syncs0 = p.stats().syncs;
    if (st == can::ReceiveStatus::kFrame) ++parts.frames;
    if (st == can::ReceiveStatus::kFrame && !f.error) handle(f, now);
    // Everything already queued before the drives judge their timeouts: a real drive sees a
    // frame when it is on the bus, so a heartbeat or SYNC that waited in this socket while
    // the plant integrated counts before the consumer and SYNC timeouts are checked.
    // Bounded: a babbling bus cannot starve the loop. Each frame at the time it was read,
    // never earlier: a frame may have arrived after the first one's `now` (bus timing
    // releases a drive's answer from its receive time).
    for (int k = 0; st == can::ReceiveStatus::kFrame && k < kDrainMax; ++k) {
      st = bus.receive(f, std::chrono::nanoseconds::zero());
      if (st != can::ReceiveStatus::kFrame) break;
      ++parts.frames;
      now = cli::monotonicNs();
      if (timed) timed->setNow(now);
      if (!f.error) handle(f, now);
    }
    lap(parts.frames_ns);
    parts.syncs = p.stats().syncs - syncs0;
    if (st == can::ReceiveStatus::kNetworkDown) continue;  // reported at the next receive
    p.poll(now);
    lap(parts.poll_ns);
    if (timed) {
      timed->pump(lap_ns);
      lap(parts.release_ns);
    }
    if (p.takeCycle() && lc) {
      publish(*lc, p, published++);
      lap(parts.publish_ns);
    }
  }
  summary(o, rig, p, bus.stats(), timed ? &*timed : nullptr, published, loop);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError, stewart::can::TransportError>(
      "stewart-plant", [&] { return run(parse(argc, argv)); });
}
