// The controller's clock as an interface: what starts cycle k. Realtime: a wall clock on absolute
// deadlines T apart (firmware/linux WallClock). Lockstep: the next cycle starts as soon as the
// loop has all TPDOs of the last one (LockstepClock), so a lockstep run is deterministic.
#pragma once

#include <cstdint>

namespace stewart::control {

struct CycleTiming {
  std::int64_t deadline_ns = 0;  ///< when the cycle was due (CLOCK_MONOTONIC)
  std::int64_t start_ns = 0;     ///< when it started
  std::int64_t lateness_ns = 0;  ///< start - deadline (the wake-up latency in realtime)
  std::uint32_t skipped = 0;     ///< grid periods skipped before this cycle (overruns)
};

class CycleClock {
 public:
  virtual ~CycleClock() = default;
  /// Blocks until the next cycle is due; returns its timing.
  virtual CycleTiming next() = 0;
  virtual bool lockstep() const = 0;
};

}  // namespace stewart::control
