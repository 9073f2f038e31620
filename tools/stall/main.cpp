// stewart-stall: the timing tests' negative control. A SCHED_FIFO process at a priority above the
// controller's, pinned to the controller's CPU, that every N periods busy-spins for a given time
// (e.g. 1.5 periods), so the controller cannot run then. It touches nothing of the controller: the
// controller is tested as it is (no test-only code in it).
//
// On CLOCK_MONOTONIC absolute deadlines: stall k starts at t0 + k * (every * period + offset), so
// a non-zero offset sweeps the stall's phase across the controller's period. Exit status:
// 0 at the end (SIGINT/SIGTERM or --wall-limit), 2 on bad arguments or when SCHED_FIFO or the CPU
// affinity is refused (a negative control that cannot preempt proves nothing).
#include <sched.h>

#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>

#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;
void onSignal(int) {
  g_stop = 1;
}

int mainBody(int argc, char** argv) {
  int cpu = -1, priority = 0;
  long every = 0;
  double period_us = 0, stall_us = 0, wall_limit_s = 0, offset_us = 0;
  CLI::App app{
      "Every N periods of T us plus D us, busy-spins S us at SCHED_FIFO priority P on "
      "CPU C (the controller's CPU, above its priority) until SIGINT/SIGTERM or "
      "--wall-limit seconds; a JSON summary on exit. The timing tests' negative control.",
      "stewart-stall"};
  stewart::cli::conventions(
      app, "stewart-stall --cpu 1 --priority 90 --period-us 20000 --stall-us 30000 --every 20");
  app.add_option("--cpu", cpu, "CPU to pin to")->required()->check(CLI::Range(0, CPU_SETSIZE - 1));
  app.add_option("--priority", priority, "SCHED_FIFO priority")
      ->required()
      ->check(CLI::Range(1, 99));
  app.add_option("--period-us", period_us, "period T [us]")
      ->required()
      ->check(CLI::Range(100.0, 1e7));
  app.add_option("--stall-us", stall_us, "stall S [us]")->required()->check(CLI::Range(1.0, 1e7));
  app.add_option("--every", every, "a stall every N periods")
      ->required()
      ->check(CLI::Range(1L, 1000000L));
  app.add_option("--offset-us", offset_us, "added to each step, sweeps the phase [us]")
      ->check(CLI::Range(0.0, 1e7));
  stewart::cli::addWallLimitFlag(app, wall_limit_s);
  stewart::cli::parse(app, argc, argv);
  if (stall_us >= period_us * static_cast<double>(every) + offset_us)
    stewart::cli::fail(
        "stewart-stall",
        "--stall-us must be shorter than --every periods (the CPU would never be free)");

  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (sched_setaffinity(0, sizeof set, &set) != 0) {
    std::fprintf(stderr, "stewart-stall: error: cannot pin to CPU %d: %s\n", cpu,
                 std::strerror(errno));
    return 2;
  }
  sched_param sp{};
  sp.sched_priority = priority;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
    std::fprintf(stderr, "stewart-stall: error: SCHED_FIFO %d refused: %s\n", priority,
                 std::strerror(errno));
    return 2;
  }
  stewart::cli::onStopSignals(onSignal, stewart::cli::OnStop::kRestartCalls);

  const auto step_ns = static_cast<std::int64_t>(period_us * 1e3) * every +
                       static_cast<std::int64_t>(offset_us * 1e3);
  const auto stall_ns = static_cast<std::int64_t>(stall_us * 1e3);
  const std::int64_t t0 = stewart::cli::monotonicNs();
  const std::int64_t end_ns =
      wall_limit_s > 0 ? t0 + static_cast<std::int64_t>(wall_limit_s * 1e9) : INT64_MAX;
  long stalls = 0;
  std::int64_t next = t0 + step_ns, spun_ns = 0;
  while (!g_stop && next < end_ns) {
    const timespec ts{static_cast<time_t>(next / 1'000'000'000),
                      static_cast<long>(next % 1'000'000'000)};
    if (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) continue;
    const std::int64_t start = stewart::cli::monotonicNs();
    while (stewart::cli::monotonicNs() - start < stall_ns) {
    }
    spun_ns += stewart::cli::monotonicNs() - start;
    ++stalls;
    next += step_ns;
    // Never catch up: a late wake-up starts the next stall one step after this one.
    while (next <= stewart::cli::monotonicNs()) next += step_ns;
  }
  std::printf("{\"stalls\": %ld, \"spun_s\": %.6f, \"cpu\": %d, \"priority\": %d}\n", stalls,
              static_cast<double>(spun_ns) / 1e9, cpu, priority);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<>("stewart-stall", [&] { return mainBody(argc, argv); });
}
