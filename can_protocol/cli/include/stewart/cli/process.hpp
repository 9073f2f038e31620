// stewart::cli process helpers every executable shares: a clock read in integer nanoseconds and
// the stop signals (SIGINT, SIGTERM) with one handler. One definition, no copies per main().
#pragma once

#include <signal.h>
#include <time.h>

#include <cstdint>

namespace stewart::cli {

/// Clock `c` (CLOCK_MONOTONIC, CLOCK_REALTIME, ...) in integer nanoseconds.
inline std::int64_t clockNs(clockid_t c) {
  timespec ts{};
  clock_gettime(c, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// CLOCK_MONOTONIC [ns]: every deadline and latency of the rig.
inline std::int64_t monotonicNs() {
  return clockNs(CLOCK_MONOTONIC);
}

/// What a stop signal does to a blocking call: restarted (SA_RESTART; the loop sees its flag at
/// the call's next timeout, as the tools that poll with one do) or interrupted with EINTR (the
/// loop sees its flag at once: the controller and the plant, whose stop is a safe stop).
enum class OnStop { kRestartCalls, kInterruptCalls };

/// `handler` for SIGINT and SIGTERM; the signal is blocked while its handler runs.
inline void onStopSignals(void (*handler)(int), OnStop mode) {
  struct sigaction sa {};
  sa.sa_handler = handler;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = mode == OnStop::kRestartCalls ? SA_RESTART : 0;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

}  // namespace stewart::cli
