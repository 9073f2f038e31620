// stewart-controller: the rig's fixed-rate controller process on SocketCAN. One control thread
// runs firmware/core's Controller on an absolute CLOCK_MONOTONIC grid (or in lockstep with the
// plant); telemetry leaves each tick through a preallocated ring that a second thread writes to
// LCM and CSV. No allocation in the tick (counted), overruns counted, never caught up; SIGINT or
// SIGTERM brings the drives to a safe stop before the process exits; SIGUSR1 is the fault reset.
#include <sched.h>
#include <sys/prctl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "stewart/can/memory_bus.hpp"
#include "stewart/can/socketcan.hpp"
#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"
#include "stewart/config/config.hpp"
#include "stewart/control/welford.hpp"
#include "stewart/controller/controller.hpp"
#include "stewart/controller/run_io.hpp"
#include "stewart/linux/alloc_counter.hpp"
#include "stewart/linux/bus_frames.hpp"
#include "stewart/linux/clocks.hpp"
#include "stewart/linux/realtime.hpp"
#include "stewart/linux/spsc_ring.hpp"
#include "telemetry_writer.hpp"

namespace {

using namespace stewart;
using linux_rt::monotonicNs;
using linux_rt::Ring;
using linux_rt::Telemetry;
using linux_rt::TelemetryWriter;

volatile std::sig_atomic_t g_stop = 0, g_reset = 0;
void onStop(int) {
  g_stop = 1;
}
void onReset(int) {
  g_reset = 1;
}

[[noreturn]] void usage(const std::string& m) {
  stewart::cli::fail("stewart-controller", m);
}

struct Options {
  std::string can, config = config::shippedConfigFile("rig.toml").string(), trajectory = "hold",
                   outer_loop, clock = "realtime";
  std::string lcm, csv, fault_record = "fault-record.csv";
  double duration_s = 0, rate_hz = -1;
  double lockstep_min_period_ms = 0;
  double progress_s = 0;  ///< wall time between progress lines [s]; 0: none
  int cpu = -2;           ///< -2: the config's
  bool configure_only = false, print_plan = false;
  std::vector<std::string> set;  ///< --set section.key=value
  controller::TrajectoryOptions traj;
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app{
      "The CANopen master (node 127) of the six drives and the control loop: boots and "
      "configures the drives by SDO (read back and verified), enables them, tracks the "
      "trajectory for --duration seconds of trajectory time (default: until "
      "SIGINT/SIGTERM), then brings the drives to a safe stop and prints a JSON summary. "
      "Flags override the rig file (docs/config.md, docs/controller.md). SIGUSR1: an "
      "explicit fault reset after a safe reaction.",
      "stewart-controller"};
  stewart::cli::conventions(
      app, "stewart-controller --can vcan0 --trajectory circle --duration 4 --csv results/ctl.csv");
  stewart::cli::addCanFlag(app, o.can, "(default: the rig file's bus.interface)");
  stewart::cli::addRunFlags(app,
                            {o.config, o.trajectory, o.outer_loop, o.csv, o.duration_s, o.rate_hz,
                             o.traj.circle_radius_m, o.traj.circle_period_s, o.set});
  app.add_option("--clock", o.clock,
                 "realtime, or lockstep: SYNC k+1 as soon as all TPDOs of cycle k are in (with "
                 "stewart-plant --clock lockstep: deterministic, equal to stewart-sil)")
      ->check(CLI::IsMember({"realtime", "lockstep"}))
      ->capture_default_str();
  app.add_option("--lockstep-min-period-ms", o.lockstep_min_period_ms,
                 "in lockstep, at least this long between SYNCs [ms] (0: none): a pace the "
                 "telemetry's consumers keep up with")
      ->check(stewart::cli::kNonNegative);
  app.add_option("--lcm", o.lcm, "telemetry on channel CONTROLLER_STATUS (udpm:// needs ttl=0)")
      ->check(stewart::cli::kLocalLcmUrl);
  app.add_option("--fault-record", o.fault_record,
                 "the supervisor's record of the last cycles, written on exit")
      ->capture_default_str();
  app.add_option("--cpu", o.cpu, "CPU to pin the loop to (default: the rig file's)");
  app.add_option("--progress", o.progress_s,
                 "every S seconds of wall time a line \"progress: cycle N, t X s of D s, STATE\" "
                 "on stderr (from the telemetry thread, never the tick; 0: none)")
      ->check(stewart::cli::kNonNegative);
  app.add_flag("--configure-only", o.configure_only,
               "boot-ups, the SDO plan with read-back and NMT start, then exit without any "
               "controlword, SYNC or master heartbeat: one JSON line per node (what was written "
               "and read back, the NMT state its heartbeat reports); exit 0, or 1 on a refusal");
  app.add_flag("--print-plan", o.print_plan,
               "print the SDO plan the master writes to each node for the rig file as JSON "
               "(rows numbered as in docs/real-drives.md) and exit; no CAN");
  stewart::cli::parse(app, argc, argv);
  return o;
}

std::string hex(std::uint32_t v, int digits) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%0*X", digits, v);
  return b;
}

/// The master's plan for every node (row numbers from 1, as docs/real-drives.md numbers them).
nlohmann::ordered_json planJson(const master::Master& m, const config::RigConfig& rig) {
  nlohmann::ordered_json nodes = nlohmann::ordered_json::array();
  for (int n = 1; n <= master::kDrives; ++n) {
    int count = 0;
    const master::SdoItem* items = m.plan(n, count);
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (int k = 0; k < count; ++k) {
      const master::SdoItem& it = items[k];
      rows.push_back({{"row", k + 1},
                      {"object", hex(it.index, 4) + ":" + std::to_string(it.sub)},
                      {"index", it.index},
                      {"sub", it.sub},
                      {"value", it.value},
                      {"size", it.size},
                      {"may_be_absent", it.may_be_absent}});
    }
    nodes.push_back({{"node", n}, {"rows", rows}});
  }
  // The bus the plan is for (a DCF names its bitrate).
  return {{"rate_hz", rig.control.rate_hz},
          {"bus",
           {{"interface", rig.bus.interface},
            {"kind", config::toString(rig.bus.kind)},
            {"nominal_bitrate_bps", rig.bus.nominal_bitrate_bps},
            {"data_bitrate_bps", rig.bus.data_bitrate_bps}}},
          {"nodes", nodes}};
}

const char* nmtName(can::NmtState s) {
  switch (s) {
    case can::NmtState::kBootUp: return "boot-up";
    case can::NmtState::kStopped: return "stopped";
    case can::NmtState::kOperational: return "operational";
    case can::NmtState::kPreOperational: return "pre-operational";
  }
  return "?";
}

/// One node's start-up as --configure-only reports it.
nlohmann::ordered_json configuredJson(const master::Master& m, int n, bool nmt_seen) {
  int count = 0;
  const master::SdoItem* items = m.plan(n, count);
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  bool all = true;
  for (int k = 0; k < count; ++k) {
    const master::SdoItem& it = items[k];
    const master::SdoOutcome& o = m.outcome(n, k);
    nlohmann::ordered_json r = {{"row", k + 1},
                                {"object", hex(it.index, 4) + ":" + std::to_string(it.sub)},
                                {"written", it.value},
                                {"status", master::toString(o.status)}};
    if (o.status == master::SdoOutcome::Status::kVerified ||
        o.status == master::SdoOutcome::Status::kMismatch)
      r["read_back"] = o.read_back;
    if (o.abort_code) r["abort"] = hex(o.abort_code, 8);
    all = all && (o.status == master::SdoOutcome::Status::kVerified ||
                  o.status == master::SdoOutcome::Status::kAbsent);
    rows.push_back(r);
  }
  const master::DriveView& d = m.drive(n);
  const bool started = m.phase() == master::Phase::kStarted;
  const char* result = !d.booted ? "no boot-up" : all && started ? "configured" : "not configured";
  return {{"node", n},
          {"result", result},
          {"booted", d.booted},
          {"nmt", nmt_seen ? nmtName(d.nmt) : "unknown"},
          {"rows", rows}};
}

/// Per-cycle timing figures, in constant memory (histograms of 10 us bins up to 100 ms).
struct TimingStats {
  static constexpr int kBins = 10000;
  static constexpr std::int64_t kBinNs = 10'000;
  std::array<std::uint32_t, kBins> latency{};
  std::uint64_t cycles = 0, late_tpdo = 0, missed_run_max = 0, missed_run = 0, late_cycles = 0;
  std::int64_t latency_max_ns = 0, tpdo_max_ns = -1, compute_max_ns = 0;
  void add(const controller::CycleRecord& r, std::int64_t period_ns) {
    ++cycles;
    const std::int64_t l = std::max<std::int64_t>(0, r.wakeup_latency_ns);
    latency[static_cast<std::size_t>(std::min<std::int64_t>(l / kBinNs, kBins - 1))]++;
    latency_max_ns = std::max(latency_max_ns, l);
    tpdo_max_ns = std::max(tpdo_max_ns, r.tpdo_last_after_sync_ns);
    compute_max_ns = std::max(compute_max_ns, r.compute_ns);
    if (r.tpdo_missing) ++late_tpdo;
    // A late cycle: woken more than half a period late, or its TPDOs missed the deadline.
    const bool late = l > period_ns / 2 || r.tpdo_missing;
    late_cycles += late;
    missed_run = late ? missed_run + 1 : 0;
    missed_run_max = std::max(missed_run_max, missed_run);
  }
  double quantileUs(double q) const {
    std::uint64_t n = 0, total = 0;
    for (auto c : latency) total += c;
    if (total == 0) return 0;
    const auto want = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(total)));
    for (int i = 0; i < kBins; ++i) {
      n += latency[static_cast<std::size_t>(i)];
      if (n >= want) return (i + 1) * kBinNs / 1e3;  // upper edge of the bin
    }
    return kBins * kBinNs / 1e3;
  }
};

void writeFaultRecord(const std::string& path, const controller::Controller& ctl) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) {
    std::fprintf(stderr, "stewart-controller: warning: cannot write the fault record to %s\n",
                 path.c_str());
    return;
  }
  std::vector<control::FaultRecordEntry> rec(
      static_cast<std::size_t>(ctl.supervisor().config().record_cycles));
  const std::size_t n = ctl.supervisor().record(rec.data(), rec.size());
  std::fprintf(f, "cycle,faults");
  for (const char* k : {"L", "L_pred"})
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",%s%d", k, i);
  std::fprintf(f, "\n");
  for (std::size_t i = 0; i < n; ++i) {
    std::fprintf(f, "%lld,%u", static_cast<long long>(rec[i].cycle), rec[i].faults);
    for (int k = 0; k < 6; ++k) std::fprintf(f, ",%.17g", rec[i].L_m(k));
    for (int k = 0; k < 6; ++k) std::fprintf(f, ",%.17g", rec[i].L_predicted_m(k));
    std::fprintf(f, "\n");
  }
  std::fclose(f);
}

/// --configure-only after the boot loop: waits for each started drive's next heartbeat (its
/// NMT state; at most two producer periods 0x1017 and the SDO timeout), taking frames without
/// polling (no master heartbeat, no SYNC, no controlword), then one JSON line per node.
int configureOnlyReport(controller::Controller& ctl, can::SocketCanTransport& bus,
                        const config::RigConfig& rig, const std::string& iface) {
  const master::Master& m = ctl.master();
  const bool started = m.phase() == master::Phase::kStarted;
  std::array<std::int64_t, master::kDrives> at_start{};
  for (int n = 1; n <= master::kDrives; ++n)
    at_start[static_cast<std::size_t>(n - 1)] = m.drive(n).last_heartbeat_ns;
  std::array<bool, master::kDrives> seen{};
  const std::int64_t wait_ns = 2 * std::int64_t{rig.controller.drive_heartbeat_ms} * 1'000'000 +
                               std::llround(rig.controller.sdo_timeout_s * 1e9);
  const std::int64_t until = monotonicNs() + wait_ns;
  can::Frame f;
  while (started && !g_stop && monotonicNs() < until) {
    bool all = true;
    for (int n = 1; n <= master::kDrives; ++n) {
      const auto k = static_cast<std::size_t>(n - 1);
      seen[k] = seen[k] || m.drive(n).last_heartbeat_ns != at_start[k];
      all = all && seen[k];
    }
    if (all) break;
    const auto st = bus.receive(f, std::chrono::milliseconds(5));
    if (st == can::ReceiveStatus::kFrame && !f.error) ctl.onFrame(f, monotonicNs());
  }
  bool ok = started;
  for (int n = 1; n <= master::kDrives; ++n) {
    const auto k = static_cast<std::size_t>(n - 1);
    seen[k] = seen[k] || m.drive(n).last_heartbeat_ns != at_start[k];
    nlohmann::ordered_json j = configuredJson(m, n, seen[k]);
    ok = ok && seen[k] && m.drive(n).nmt == can::NmtState::kOperational;
    std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
              << std::endl;
  }
  if (!started) {
    std::fprintf(stderr, "stewart-controller: error: configure-only on %s: %s\n", iface.c_str(),
                 m.phase() == master::Phase::kFailed ? m.error() : "stopped before NMT start");
    return 1;
  }
  if (!ok) {
    std::fprintf(stderr,
                 "stewart-controller: error: configure-only on %s: NMT start sent, but not every "
                 "drive reported operational in its heartbeat within %.0f ms\n",
                 iface.c_str(), static_cast<double>(wait_ns) / 1e6);
    return 1;
  }
  std::fprintf(stderr,
               "stewart-controller: configure-only on %s: 6 drives configured, read back and "
               "operational; no controlword sent\n",
               iface.c_str());
  return 0;
}

int run(const Options& o) {
  config::RigConfig rig = config::loadRigConfig(o.config, config::parseOverrides(o.set));
  for (const auto& w : rig.warnings)
    std::fprintf(stderr, "stewart-controller: warning: %s\n", w.c_str());
  if (o.rate_hz > 0) rig.control.rate_hz = o.rate_hz;
  if (!o.outer_loop.empty())
    rig.control.outer_loop =
        o.outer_loop == "pd" ? config::OuterLoop::kPd : config::OuterLoop::kLqr;
  if (o.cpu != -2) rig.controller.cpu = o.cpu;
  const bool lockstep = o.clock == "lockstep";
  const std::string iface = o.can.empty() ? rig.bus.interface : o.can;
  if (o.print_plan) {
    can::MemoryBus nowhere;
    const master::Master m(controller::settingsFor(rig).master, nowhere.attach(1));
    std::cout << planJson(m, rig).dump() << std::endl;
    return 0;
  }

  // Start-up checks: the bus budget, then the trajectory against the stroke and force limits.
  const master::BudgetCheck budget =
      master::checkBusBudget(controller::busLoadInputFor(rig), rig.bus.budget_ceiling);
  if (!budget.ok) {
    std::fprintf(stderr, "stewart-controller: error: bus budget refused: %s\n",
                 budget.message.c_str());
    return 2;
  }
  const controller::Settings settings = controller::settingsFor(rig);
  const model::Model nominal(rig.nominal);
  std::string why;
  const auto traj = controller::checkedTrajectory(o.trajectory, nominal, rig, settings, o.traj,
                                                  o.duration_s > 0 ? o.duration_s : 60.0, why);
  if (!traj) {
    std::fprintf(stderr, "stewart-controller: error: trajectory refused: %s\n", why.c_str());
    return 2;
  }

  std::unique_ptr<lcm::LCM> lc;
  if (!o.lcm.empty()) {
    lc = std::make_unique<lcm::LCM>(o.lcm);
    if (!lc->good()) {
      std::fprintf(stderr,
                   "stewart-controller: error: cannot open LCM at '%s' (is there a multicast "
                   "route? tools/vm/hil-env.sh adds one on lo)\n",
                   o.lcm.c_str());
      return 2;
    }
  }
  std::FILE* csv = nullptr;
  if (!o.csv.empty()) {
    csv = std::fopen(o.csv.c_str(), "w");
    if (!csv) usage("cannot write --csv " + o.csv);
    controller::writeCsvHeader(csv);
  }

  can::SocketCanOptions so;
  so.fd = rig.bus.kind == config::BusKind::kFd;
  so.rcvbuf_bytes = 1 << 20;
  can::SocketCanTransport bus(iface, so);

  cli::onStopSignals(onStop, cli::OnStop::kInterruptCalls);
  struct sigaction sa {};
  sa.sa_handler = onReset;
  sigaction(SIGUSR1, &sa, nullptr);
  prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);

  // Real-time set-up. In lockstep the thread stays on one CPU so that the RPDOs and the next
  // SYNC leave in order (vcan delivers per CPU: frames sent from two CPUs can be reordered).
  linux_rt::RealtimeOptions ro;
  ro.fifo_priority = rig.controller.fifo_priority;
  ro.cpu = rig.controller.cpu;
  if (lockstep && ro.cpu < 0) ro.cpu = sched_getcpu();
  const linux_rt::RealtimeReport rt = linux_rt::setupRealtime(ro);
  for (const auto& n : rt.notices)
    std::fprintf(stderr, "stewart-controller: notice: %s\n", n.c_str());

  auto ring = std::make_unique<Ring>();
  TelemetryWriter writer(*ring, lc.get(), csv, o.progress_s, o.duration_s);
  controller::Controller ctl(nominal, settings, *traj, bus);
  std::fprintf(
      stderr,
      "stewart-controller: master on %s, %.6g Hz (%s clock), %s, %s; TPDO deadline %.0f us "
      "after SYNC; %s\n",
      iface.c_str(), rig.control.rate_hz, o.clock.c_str(), config::toString(rig.control.outer_loop),
      traj->describe().c_str(), static_cast<double>(settings.tpdo_deadline_ns) / 1e3,
      budget.message.c_str());

  can::Frame f;
  const auto take = [&ctl](const can::Frame& fr, std::int64_t t_ns) {
    linux_rt::deliverFrame(ctl, fr, t_ns);
  };
  // Everything already queued, without waiting; a receive that met ENETDOWN ends it.
  const auto drain = [&] {
    for (can::ReceiveStatus st;
         (st = bus.receive(f, std::chrono::nanoseconds::zero())) != can::ReceiveStatus::kTimeout;) {
      if (st == can::ReceiveStatus::kNetworkDown) return ctl.onNetworkDown();
      take(f, monotonicNs());
    }
  };
  const std::int64_t T = settings.period_ns;
  std::int64_t now = monotonicNs();
  ctl.startBoot(now);
  // Boot: NMT reset, boot-ups, SDO configuration (not time-critical; allocation not counted).
  while (!ctl.cyclic() && !ctl.finished() && !g_stop) {
    const auto st = bus.receive(f, std::chrono::milliseconds(1));
    now = monotonicNs();
    if (st == can::ReceiveStatus::kNetworkDown) {
      std::fprintf(stderr, "stewart-controller: error: %s went down during boot\n", iface.c_str());
      return 1;
    }
    if (st == can::ReceiveStatus::kFrame) take(f, now);
    // Configure-only stops at the NMT start, before a poll would send the master's first
    // heartbeat: the drives' consumer (0x1016) never starts, so they stay operational.
    if (o.configure_only && ctl.master().phase() == master::Phase::kStarted) break;
    ctl.poll(now);
  }
  if (o.configure_only) return configureOnlyReport(ctl, bus, rig, iface);
  if (g_stop && !ctl.cyclic()) {
    std::fprintf(stderr, "stewart-controller: stopped during boot\n");
    return 1;
  }

  TimingStats stats;
  Telemetry tele;
  control::Welford period, exec;
  std::unique_ptr<control::CycleClock> clock;
  const std::int64_t first = monotonicNs() + T;
  if (lockstep)
    clock = std::make_unique<linux_rt::LockstepClock>(std::llround(o.lockstep_min_period_ms * 1e6));
  else
    clock = std::make_unique<linux_rt::WallClock>(T, first);
  const bool counter = linux_rt::allocationCounterLinked();
  linux_rt::armAllocationCounter();
  std::int64_t grid = 0, last_sync = 0, last_sync_sent = 0;
  std::uint64_t overruns = 0;
  bool stop_requested = false;
  while (!ctl.finished()) {
    const control::CycleTiming ct = clock->next();
    linux_rt::TickAllocationScope tick;
    now = ct.start_ns;
    overruns += ct.skipped;
    grid = lockstep ? grid + 1 : (ct.deadline_ns - first) / T;
    drain();
    ctl.poll(now);
    if (g_stop && !stop_requested) {
      ctl.requestStop();
      stop_requested = true;
    }
    bool reset_refused = false, reset_noted = false;
    if (g_reset) {
      g_reset = 0;
      reset_refused = !ctl.resetFaults();
      reset_noted = !reset_refused && ctl.resetNote()[0] != '\0';
    }
    const std::int64_t sync_ns = monotonicNs();
    // Never two SYNCs closer than T/2 on the bus: a thread preempted between its wake-up and the
    // end of the SYNC's send() (a higher-priority process took the CPU) put that SYNC on the bus
    // late, and this one would follow it closely. Measured from when the last send() returned
    // (on vcan the frame is on the "bus" within send(); a real interface queues it, in order),
    // such a cycle is skipped and counted like a missed grid point; nothing catches up.
    if (!lockstep && last_sync_sent != 0 && sync_ns - last_sync_sent < T / 2) {
      ++overruns;
      continue;
    }
    ctl.beginCycle(sync_ns, grid);
    last_sync_sent = monotonicNs();
    const std::int64_t deadline =
        lockstep ? sync_ns + controller::kLockstepWaitNs : ctl.tpdoDeadlineNs();
    while (!ctl.inputsComplete()) {
      now = monotonicNs();
      if (now >= deadline) break;
      const auto st = bus.receive(
          f, std::chrono::nanoseconds(std::min<std::int64_t>(deadline - now, 1'000'000)));
      // The interface went down: the cycle goes on without TPDOs (the supervisor's bus-down
      // fault; sends meet ENETDOWN and are counted) until it is back, then the reaction's
      // quick stop reaches the drives.
      if (st == can::ReceiveStatus::kNetworkDown) {
        ctl.onNetworkDown();
        break;
      }
      if (st == can::ReceiveStatus::kFrame) take(f, monotonicNs());
      if (lockstep) ctl.poll(monotonicNs());
    }
    // What else is already queued (e.g. a drive that froze sends the TPDO of the last SYNC and
    // of this one back to back): the newest position of each drive counts.
    drain();
    const std::int64_t t0 = monotonicNs();
    controller::CycleRecord r = ctl.endCycle(t0);
    const std::int64_t t1 = monotonicNs();
    r.wakeup_latency_ns = ct.lateness_ns;
    r.compute_ns = t1 - t0;
    r.overruns = overruns;
    stats.add(r, T);
    if (last_sync) period.add(static_cast<double>(sync_ns - last_sync) * 1e-9);
    exec.add(static_cast<double>(r.compute_ns) * 1e-9);
    last_sync = sync_ns;
    tele.r = r;
    tele.period_mean_s = period.mean();
    tele.period_std_s = period.stddev();
    tele.exec_mean_s = exec.mean();
    tele.exec_std_s = exec.stddev();
    tele.notice[0] = '\0';
    if (reset_refused) std::snprintf(tele.notice, sizeof tele.notice, "%s", ctl.resetRefusal());
    if (reset_noted) std::snprintf(tele.notice, sizeof tele.notice, "%s", ctl.resetNote());
    ring->push(tele);
    if (!stop_requested && o.duration_s > 0 && r.t_s >= o.duration_s) {
      ctl.requestStop();
      stop_requested = true;
    }
  }
  linux_rt::disarmAllocationCounter();
  const std::uint64_t allocations = linux_rt::allocationsInTicks();
  writer.finish();
  if (csv) std::fclose(csv);
  writeFaultRecord(o.fault_record, ctl);
  const controller::Controller::BusStateCounters& bc = ctl.busStateCounters();
  if (bc.net_downs)
    std::fprintf(stderr, "stewart-controller: %s was down in %llu cycles\n", iface.c_str(),
                 static_cast<unsigned long long>(bc.net_downs));
  if (ctl.error()[0]) std::fprintf(stderr, "stewart-controller: error: %s\n", ctl.error());

  const auto& sv = ctl.supervisor().verdict();
  const auto& mc = ctl.master().counters();
  const can::TransportStats ts = bus.stats();
  std::fprintf(stderr, "stewart-controller: allocations in tick: %llu%s\n",
               static_cast<unsigned long long>(allocations),
               counter ? "" : " (counter not linked)");
  const auto u = [](auto v) { return static_cast<unsigned long long>(v); };
  nlohmann::ordered_json j = {
      {"state", controller::toString(ctl.state())},
      {"error", ctl.error()},
      {"clock", o.clock},
      {"rate_hz", rig.control.rate_hz},
      {"outer_loop", config::toString(rig.control.outer_loop)},
      {"trajectory", traj->describe()},
      {"cycles", u(stats.cycles)},
      {"run_start_cycle", ctl.runStartCycle()},
      {"allocations_in_tick", u(allocations)},
      {"overruns", u(overruns)},
      {"late_cycles", u(stats.late_cycles)},
      {"late_cycle_fraction",
       stats.cycles ? static_cast<double>(stats.late_cycles) / static_cast<double>(stats.cycles)
                    : 0.0},
      {"longest_late_run", u(stats.missed_run_max)},
      {"tpdo_missed_cycles", u(stats.late_tpdo)},
      {"wakeup_latency_p50_us", stats.quantileUs(0.5)},
      {"wakeup_latency_p99_us", stats.quantileUs(0.99)},
      {"wakeup_latency_p999_us", stats.quantileUs(0.999)},
      {"wakeup_latency_max_us", static_cast<double>(stats.latency_max_ns) / 1e3},
      {"tpdo_after_sync_max_us", static_cast<double>(stats.tpdo_max_ns) / 1e3},
      {"compute_max_us", static_cast<double>(stats.compute_max_ns) / 1e3},
      {"period_mean_s", period.mean()},
      {"period_std_s", period.stddev()},
      {"exec_mean_s", exec.mean()},
      {"exec_std_s", exec.stddev()},
      {"reaction", sv.cause != 0},
      {"cause", sv.cause ? control::faultName(sv.cause) : ""},
      {"latched_cycle", sv.latched_cycle},
      {"fault_record", o.fault_record},
      {"syncs", u(mc.syncs)},
      {"tpdos", u(mc.tpdos)},
      {"rpdos", u(mc.rpdos)},
      {"emcys", u(mc.emcys)},
      {"sent", u(ts.sent)},
      {"received", u(ts.received)},
      {"kernel_drops", u(ts.kernel_drops)},
      {"send_failures", u(mc.send_failures)},
      {"telemetry_dropped", u(ring->dropped())},
      {"lcm_published", writer.published()},
  };
  for (const auto& [name, n] : controller::anomalyCounts(mc, ctl.tpdoIntake().counters()))
    j[name] = n;
  // The bus's own state: error frames and the changes they reported, cycles with the
  // interface down, frames the TX queue refused.
  j["error_frames"] = u(ts.error_frames);
  j["error_warnings"] = u(bc.warnings);
  j["error_passives"] = u(bc.passives);
  j["bus_offs"] = u(bc.bus_offs);
  j["bus_restarts"] = u(bc.restarts);
  j["net_down_cycles"] = u(bc.net_downs);
  j["tx_refused"] = u(mc.tx_refused);
  j["tx_net_down"] = u(mc.tx_net_down);
  j["realtime"] = {{"fifo", rt.fifo},
                   {"priority", rt.priority},
                   {"memory_locked", rt.memory_locked},
                   {"pinned", rt.pinned}};
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
            << std::endl;
  if (ctl.state() == controller::RunState::kFailed) return 1;
  return allocations == 0 ? 0 : 3;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError, stewart::can::TransportError>(
      "stewart-controller", [&] { return run(parse(argc, argv)); });
}
