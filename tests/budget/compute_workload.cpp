// The compute budget's workload: the rig of a rig file in one process (sil::SilRig, lockstep,
// deterministic) on the circle, with callgrind's counters zeroed before the measured cycles and
// dumped after them (CALLGRIND_ZERO_STATS, CALLGRIND_DUMP_STATS_AT). check_budget.py runs it under
// callgrind once per budgeted function (--toggle-collect: the tick CtcController::step, the
// controller's intake Controller::onFrame, the plant's period Plant::onFrame) and divides the
// instructions counted by the cycles this program prints.
//
//   compute_workload --config config/rig.toml [--warmup-s 1.0] [--cycles 500] [--slow-tick N]
//
// --slow-tick N: the budget's negative control. The tick evaluates its reference through the
// trajectory's virtual at(); wrapped, each evaluation does N dependent multiply-adds more, so the
// tick costs a known amount more without a change to the shipped code.
//
//   compute_workload --config config/rig.toml --each-cycle [--scenario FILE] [--duration S]
//                    [--stall AT_S:PERIODS[:NODES]]
//
// --each-cycle: the worst case (check_budget.py --worst-case). The whole run, from the first
// cycle after the boot to the safe stop (after a reaction: its safe stop), with the counters dumped
// after every cycle, and one JSON line per cycle saying what it was (state, FK iterations, missing
// TPDOs, faults), so that each cycle's count can be told where it comes from. --stall: one stall
// of the whole rig, as stewart-sil's (docs/stalls.md).
//
// Outside valgrind the client requests are a few no-op instructions: the program runs as is.
#include <valgrind/callgrind.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "stewart/controller/controller.hpp"
#include "stewart/controller/run_io.hpp"
#include "stewart/sil/sil_rig.hpp"
#include "stewart/sil/stall_spec.hpp"

namespace {

using namespace stewart;

[[noreturn]] void fail(const std::string& why) {
  std::fprintf(stderr, "compute_workload: error: %s\n", why.c_str());
  std::exit(1);
}

struct Options {
  std::string config;
  double warmup_s = 1.0;  ///< trajectory time before the measured cycles [s] (the circle's ramp)
  long cycles = 500;      ///< measured cycles
  int slow_tick = 0;      ///< extra multiply-adds per reference evaluation
  bool each_cycle = false;
  std::string scenario;   ///< a plant scenario (--each-cycle)
  double duration_s = 4;  ///< the circle's trajectory time (--each-cycle) [s]
  sil::StallSpec stall;   ///< --each-cycle: a stall (none while at_s < 0)
};

/// A trajectory with `n` dependent multiply-adds more per evaluation, its reference unchanged.
class SlowedTrajectory final : public control::Trajectory {
 public:
  SlowedTrajectory(const control::Trajectory& inner, int n) : inner_(inner), n_(n) {}
  control::Reference at(double t_s) const override {
    double acc = t_s;
    for (int i = 0; i < n_; ++i) acc = acc * 0.999999 + 1e-9;
    sink_ = acc;  // a volatile store: the chain is not optimised away
    return inner_.at(t_s);
  }
  std::string describe() const override { return inner_.describe(); }

 private:
  const control::Trajectory& inner_;
  int n_;
  mutable volatile double sink_ = 0.0;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--each-cycle") {
      o.each_cycle = true;
      continue;
    }
    if (i + 1 >= argc)
      fail("flag " + a + " needs a value (usage: --config FILE [--warmup-s S] [--cycles N])");
    const std::string v = argv[++i];
    if (a == "--config") {
      o.config = v;
    } else if (a == "--warmup-s") {
      o.warmup_s = std::stod(v);
    } else if (a == "--cycles") {
      o.cycles = std::stol(v);
    } else if (a == "--slow-tick") {
      o.slow_tick = std::stoi(v);
    } else if (a == "--scenario") {
      o.scenario = v;
    } else if (a == "--duration") {
      o.duration_s = std::stod(v);
    } else if (a == "--stall") {
      std::string why;
      const auto st = sil::parseStall(v, why);
      if (!st) fail("--stall " + why);
      o.stall = *st;
    } else {
      fail("unknown flag " + a);
    }
  }
  if (o.config.empty()) fail("--config FILE is required");
  if (o.cycles <= 0) fail("--cycles must be positive");
  return o;
}

/// --each-cycle: the whole run, a dump and a JSON line per cycle.
int eachCycle(const Options& o, const config::RigConfig& rig, const controller::Settings& settings,
              const model::Model& nominal) {
  std::string why;
  const auto circle = controller::checkedTrajectory(
      "circle", nominal, rig, settings, controller::TrajectoryOptions{}, o.duration_s, why);
  if (!circle) fail("circle refused: " + why);
  const config::Scenario scenario =
      o.scenario.empty() ? config::Scenario{} : config::loadScenario(o.scenario);
  sil::SilRig sim(rig, scenario, settings, nominal, *circle);
  controller::Controller& ctl = sim.controller();
  if (!sim.boot()) fail(std::string("boot failed: ") + ctl.error());
  bool stop_sent = false, stalled = o.stall.at_s < 0;
  long k = 0;
  CALLGRIND_ZERO_STATS;
  while (!ctl.finished()) {
    const controller::CycleRecord& r = sim.cycle();
    CALLGRIND_DUMP_STATS;
    std::printf(
        "{\"k\": %ld, \"cycle\": %lld, \"t_s\": %.6f, \"state\": \"%s\", \"fk_iterations\": "
        "%d, \"tpdo_missing\": %u, \"faults\": %u, \"saturated\": %d}\n",
        k++, static_cast<long long>(r.cycle), r.t_s, controller::toString(r.state), r.fk_iterations,
        r.tpdo_missing, r.faults, r.saturated ? 1 : 0);
    // As stewart-sil: the safe stop at the end of the trajectory, or once a reaction began.
    if (!stalled && r.state == controller::RunState::kRunning && r.t_s >= o.stall.at_s) {
      sim.stall(o.stall.periods, o.stall.late_nodes, o.stall.across_sync);
      stalled = true;
    }
    const bool reacting = r.state == controller::RunState::kReacting;
    if (!stop_sent &&
        (reacting || (r.state == controller::RunState::kRunning && r.t_s >= o.duration_s))) {
      ctl.requestStop();
      stop_sent = true;
    }
  }
  return 0;
}

int run(const Options& o) {
  const config::RigConfig rig = config::loadRigConfig(o.config);
  const controller::Settings settings = controller::settingsFor(rig);
  const model::Model nominal(rig.nominal);
  if (o.each_cycle) return eachCycle(o, rig, settings, nominal);
  const double period_s = 1.0 / rig.control.rate_hz;
  const double duration_s = o.warmup_s + static_cast<double>(o.cycles + 10) * period_s;
  std::string why;
  const auto circle = controller::checkedTrajectory(
      "circle", nominal, rig, settings, controller::TrajectoryOptions{}, duration_s, why);
  if (!circle) fail("circle refused: " + why);
  const SlowedTrajectory reference(*circle, o.slow_tick);
  sil::SilRig sim(rig, config::Scenario{}, settings, nominal,
                  o.slow_tick > 0 ? static_cast<const control::Trajectory&>(reference) : *circle);
  if (!sim.boot()) fail(std::string("boot failed: ") + sim.controller().error());
  // Uninstrumented: the boot, the enable sequence and the circle's ramp.
  for (;;) {
    const controller::CycleRecord& r = sim.cycle();
    if (sim.controller().finished())
      fail(std::string("the run ended: ") + sim.controller().error());
    if (r.state == controller::RunState::kRunning && r.t_s >= o.warmup_s) break;
  }
  double fk_iterations = 0;
  CALLGRIND_ZERO_STATS;
  for (long k = 0; k < o.cycles; ++k) {
    const controller::CycleRecord& r = sim.cycle();
    if (r.state != controller::RunState::kRunning)
      fail("cycle " + std::to_string(r.cycle) +
           " is not running: " + controller::toString(r.state));
    fk_iterations += r.fk_iterations;
  }
  CALLGRIND_DUMP_STATS_AT("measured cycles");
  std::printf("{\"cycles\": %ld, \"rate_hz\": %.17g, \"fk_iterations_per_cycle\": %.17g}\n",
              o.cycles, rig.control.rate_hz, fk_iterations / static_cast<double>(o.cycles));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    fail(e.what());
  }
}
