// Random-sequence fuzz driver of the two state machines that read the bus (gcc, no libFuzzer):
// `--target drive`: one emulated drive (plant_sim/drive) fed random NMT, SDO, PDO, SYNC,
// heartbeat and foreign frames, random samples, time steps and raised faults;
// `--target controller`: the controller's receive path and cycle (firmware/core) in the whole
// lockstep rig (sil::SilRig, the circle), with random frames of the rig's IDs interleaved with its
// cycles, reaching the controller as a third node on the bus would send them.
// Invariants checked after every step (a violation prints the seed and step, exit 1):
//   drive: force only in operation enabled (target, within 0x6072) or on a stop (quick stop or
//   fault reaction); operation enabled entered only from ready to switch on / switched on (the
//   CiA 402 enable sequence); it sends only on its own COB-IDs; no exception.
//   controller: every commanded force within +-0x6072; no enable command (shutdown, switch on,
//   enable operation) once it reacted or stopped; no drive of the plant enabled except through
//   the sequence; no exception (a diverging plant throws).
//   bus_state_fuzz --target drive|controller [--executions N] [--seconds S] [--min-executions N]
//                  [--seed N]
// Runs until N executions (a seeded run: the same inputs on every machine) or S seconds, whichever
// comes first; with only one of the two given, only that one ends the run (no limit at all: 10 s).
// Prints "executions: N"; exits 1 on a violation or below the minimum execution count, 2 on usage.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <random>
#include <string>

#include "run_budget.hpp"
#include "stewart/can/cia402.hpp"
#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/config/config.hpp"
#include "stewart/control/trajectory.hpp"
#include "stewart/drive/drive.hpp"
#include "stewart/sil/sil_rig.hpp"

namespace {

using namespace stewart;
using can::Frame;
using drive::State;

std::mt19937_64 g_rng;
long g_step = 0;
unsigned long long g_seed = 0;

[[noreturn]] void violation(const std::string& what) {
  std::printf("VIOLATION at step %ld (seed %llu): %s\n", g_step, g_seed, what.c_str());
  std::exit(1);
}

std::uint32_t rnd(std::uint32_t n) {  // uniform in [0, n)
  return static_cast<std::uint32_t>(g_rng() % n);
}

/// A frame on one of `ids` (or, 1 in 8, any 11-bit ID), random length 0..8, random data; 1 in 16
/// each RTR, extended, or FD with up to 64 bytes.
Frame randomFrame(const std::uint32_t* ids, std::size_t n_ids) {
  Frame f;
  f.id = rnd(8) == 0 ? rnd(0x800) : ids[rnd(static_cast<std::uint32_t>(n_ids))];
  const std::uint32_t flags = rnd(16);
  f.rtr = flags == 0;
  f.extended = flags == 1;
  f.fd = flags == 2;
  if (f.extended) f.id |= rnd(0x20000000) & ~0x7FFu;
  f.len = static_cast<std::uint8_t>(f.fd ? rnd(65) : rnd(9));
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(rnd(256));
  return f;
}

/// CiA 402: operation enabled is entered from ready to switch on (3 + 4) or switched on (4).
bool enableAllowed(State before, State after) {
  return after != State::kOperationEnabled || before == State::kOperationEnabled ||
         before == State::kReadyToSwitchOn || before == State::kSwitchedOn;
}

void checkForce(const drive::Drive& d) {
  const drive::ForceCommand c = d.force();
  const State s = d.powerState();
  using M = drive::ForceCommand::Mode;
  if (c.mode == M::kTarget && s != State::kOperationEnabled)
    violation("force target outside operation enabled");
  if (c.mode == M::kStop && s != State::kQuickStopActive && s != State::kFaultReactionActive)
    violation("stop loop outside quick stop / fault reaction");
  if (c.mode == M::kTarget && !(std::abs(c.target_N) <= c.max_force_N))
    violation("target force beyond 0x6072");
}

// --- drive ---------------------------------------------------------------------------------------

struct DriveTarget {
  static constexpr std::uint8_t kNode = 3;
  can::MemoryBus bus;
  can::MemoryEndpoint& master = bus.attach(4096);
  can::MemoryEndpoint& dev = bus.attach(4096);
  drive::Drive d{kNode, settings(), dev};
  std::int64_t now = 1'000'000'000;
  std::uint8_t counter = 0;

  static drive::DriveSettings settings() {
    drive::DriveSettings s;
    s.brake = true;
    return s;
  }
  DriveTarget() { d.powerOn(now); }

  /// A message the codec can encode (some random SDOs it refuses) to the drive.
  void deliver(const can::Message& m) {
    if (const auto f = can::encode(m)) d.onFrame(*f, now);
  }

  void drain() {
    Frame f;
    while (master.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      const std::uint32_t id = f.id;
      const bool own = id == 0x080u + kNode || id == 0x700u + kNode || id == 0x580u + kNode ||
                       id == 0x180u + kNode || id == 0x280u + kNode || id == 0x380u + kNode ||
                       id == 0x480u + kNode;
      if (!own || f.extended || f.rtr) violation("drive sent on COB-ID " + std::to_string(id));
    }
  }

  void step() {
    const State before = d.powerState();
    static const std::uint32_t kIds[] = {0x000,         0x080,         0x200 + kNode, 0x300 + kNode,
                                         0x400 + kNode, 0x500 + kNode, 0x600 + kNode, 0x77F,
                                         0x700 + kNode, 0x180 + kNode, 0x200,         0x601};
    switch (rnd(10)) {
      case 0:
      case 1:
      case 2: {  // a random frame of the drive's IDs
        const Frame f = randomFrame(kIds, std::size(kIds));
        if (!f.error && !f.extended && !f.rtr && f.id == can::cob::kSync) {
          if (const auto s = can::decodeSync(f)) {
            d.onSync(s->counter, now, sample());
          } else {
            d.onBadSync();
          }
        } else {
          d.onFrame(f, now);
        }
        break;
      }
      case 3: {  // a well-formed SDO download to a random object of the dictionary
        can::Sdo q{kNode,
                   true,
                   can::SdoKind::kDownload,
                   0,
                   0,
                   static_cast<std::uint32_t>(g_rng()),
                   static_cast<std::uint8_t>(1 + rnd(4))};
        static const std::uint16_t kIdx[] = {0x1006, 0x1016, 0x1017, 0x1019, 0x1400, 0x1600, 0x1800,
                                             0x1A00, 0x1401, 0x1801, 0x6007, 0x6040, 0x605A, 0x605E,
                                             0x6060, 0x6071, 0x6072, 0x6076, 0x607D, 0x6085};
        q.index = kIdx[rnd(std::size(kIdx))];
        q.subindex = static_cast<std::uint8_t>(rnd(6));
        deliver(q);
        break;
      }
      case 4: {  // an NMT command to it or all
        static const can::NmtCommand kCmd[] = {
            can::NmtCommand::kStart, can::NmtCommand::kStop, can::NmtCommand::kEnterPreOperational,
            can::NmtCommand::kResetNode, can::NmtCommand::kResetCommunication};
        deliver(can::Nmt{kCmd[rnd(5)], static_cast<std::uint8_t>(rnd(2) ? 0 : kNode)});
        break;
      }
      case 5: {  // an RPDO1 with a controlword of the enable sequence (or any), and a force
        static const std::uint16_t kCw[] = {0x0006, 0x0007, 0x000F, 0x0002, 0x0000, 0x0080, 0x0086};
        const auto cw = rnd(4) ? kCw[rnd(std::size(kCw))] : static_cast<std::uint16_t>(g_rng());
        deliver(can::Rpdo1{kNode, cw, static_cast<std::int16_t>(g_rng())});
        break;
      }
      case 6:
        d.onSync(counter = static_cast<std::uint8_t>(counter % 240 + 1), now, sample());
        break;
      case 7: deliver(can::Heartbeat{can::kMasterNode, can::NmtState::kOperational}); break;
      case 8:
        now += static_cast<std::int64_t>(rnd(5'000'000));
        d.poll(now);
        break;
      case 9:
        if (rnd(8) == 0) d.raiseFault(static_cast<std::uint16_t>(g_rng()), now);
        if (rnd(4) == 0) d.setBrakeClosed(rnd(2) == 0);
        if (rnd(64) == 0) d.powerOn(now);
        break;
    }
    if (!enableAllowed(before, d.powerState()))
      violation("operation enabled entered from state " + std::to_string(static_cast<int>(before)));
    checkForce(d);
    drain();
  }

  drive::Sample sample() {
    return {static_cast<std::int32_t>(g_rng()),
            static_cast<std::int32_t>(rnd(2'000'001)) - 1'000'000,
            static_cast<std::int16_t>(g_rng())};
  }
};

// --- controller ----------------------------------------------------------------------------------

struct ControllerTarget {
  config::RigConfig rig;
  controller::Settings settings;
  model::Model nominal;
  control::CircleTrajectory circle;
  std::unique_ptr<sil::SilRig> sim;
  std::array<State, 6> last{};
  int cycles = 0;

  explicit ControllerTarget(const config::RigConfig& r)
      : rig(r),
        settings(controller::settingsFor(r)),
        nominal(r.nominal),
        circle(r.nominal.home, 0.01, 2.0, 1.0) {
    fresh();
  }

  void fresh() {
    sim = std::make_unique<sil::SilRig>(rig, config::Scenario{}, settings, nominal, circle);
    if (!sim->boot()) violation(std::string("rig did not boot: ") + sim->controller().error());
    for (int n = 1; n <= 6; ++n)
      last[static_cast<std::size_t>(n - 1)] = sim->plant().drive(n).powerState();
    cycles = 0;
  }

  /// Returns the executions done: the frames injected and the cycle.
  long step() {
    static const std::uint32_t kIds[] = {0x000, 0x080, 0x081, 0x083, 0x181, 0x182, 0x183, 0x184,
                                         0x185, 0x186, 0x281, 0x581, 0x584, 0x701, 0x706, 0x77F};
    // What a third node would send to the drives: NMT, SYNC, RPDOs, SDO requests, heartbeats.
    static const std::uint32_t kPlantIds[] = {0x000, 0x080, 0x201, 0x203, 0x206,
                                              0x301, 0x601, 0x604, 0x606, 0x77F};
    long n = 0;
    const std::uint32_t k = rnd(32);  // 0..31 frames between two cycles
    for (std::uint32_t j = 0; j < k; ++j, ++n) {
      const Frame f = randomFrame(kIds, std::size(kIds));
      sim->controller().onFrame(f, sim->now());
      if (rnd(4) == 0) sim->plant().onFrame(f, sim->now());  // the drives see it too
      if (rnd(8) == 0)
        sim->plant().onFrame(randomFrame(kPlantIds, std::size(kPlantIds)), sim->now());
    }
    const controller::CycleRecord& r = sim->cycle();
    ++n;
    ++cycles;
    for (int i = 0; i < 6; ++i) {
      const auto pm = r.force_per_mille[static_cast<std::size_t>(i)];
      if (std::abs(pm) > settings.max_force_per_mille) violation("force beyond 0x6072");
    }
    using controller::RunState;
    namespace cw = can::cia402::controlword;
    if (r.state == RunState::kReacting || r.state == RunState::kStopped ||
        r.state == RunState::kFailed) {
      for (const std::uint16_t c : r.controlword)
        if (c == cw::kEnableOperation || c == cw::kSwitchOn || c == cw::kShutdown)
          violation("enable command after a reaction or stop");
    }
    for (int n6 = 1; n6 <= 6; ++n6) {
      auto& before = last[static_cast<std::size_t>(n6 - 1)];
      const State now = sim->plant().drive(n6).powerState();
      if (!enableAllowed(before, now)) violation("a drive enabled outside the sequence");
      checkForce(sim->plant().drive(n6));
      before = now;
    }
    if (sim->controller().finished() || cycles > 1500) fresh();
    return n;
  }
};

int usage(const char* msg) {
  std::fprintf(stderr,
               "bus_state_fuzz: %s\nusage: bus_state_fuzz --target drive|controller [--seconds S] "
               "[--executions N] [--min-executions N] [--seed N]\n",
               msg);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string target;
  double seconds = -1;  // < 0: not given
  long min_exec = 0, max_exec = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return usage(("missing value for " + a).c_str());
    const char* v = argv[++i];
    if (a == "--target")
      target = v;
    else if (a == "--seconds")
      seconds = std::atof(v);
    else if (a == "--min-executions")
      min_exec = std::atol(v);
    else if (a == "--executions")
      max_exec = std::atol(v);
    else if (a == "--seed")
      g_seed = std::strtoull(v, nullptr, 10);
    else
      return usage(("unknown flag " + a).c_str());
  }
  if (target != "drive" && target != "controller") return usage("--target drive|controller");
  g_rng.seed(g_seed);
  const fuzz::RunBudget budget(max_exec, seconds, 10.0);
  long executions = 0;
  try {
    if (target == "drive") {
      DriveTarget t;
      while (budget.more(executions))
        for (int j = 0; j < 1000 && budget.belowCount(executions); ++j, ++g_step, ++executions)
          t.step();
    } else {
      const config::RigConfig rig =
          config::loadRigConfig(std::string(STEWART_CONFIG_DIR) + "/rig.toml");
      ControllerTarget t(rig);
      while (budget.more(executions))
        for (int j = 0; j < 100 && budget.belowCount(executions); ++j, ++g_step)
          executions += t.step();
    }
  } catch (const std::exception& e) {
    violation(std::string("exception: ") + e.what());
  }
  std::printf("executions: %ld in %.1f s (seed %llu)\n", executions, budget.elapsedS(), g_seed);
  if (executions < min_exec) {
    std::printf("below the minimum of %ld executions\n", min_exec);
    return 1;
  }
  return 0;
}
