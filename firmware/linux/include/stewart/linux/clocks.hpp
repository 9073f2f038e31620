// The two clocks of the controller on Linux. WallClock: CLOCK_MONOTONIC absolute deadlines on a
// fixed grid t0 + k T (clock_nanosleep TIMER_ABSTIME). After an overrun it never catches up: the
// next deadline is the first grid point at least T/2 after the cycle that overran, so no two
// cycles start closer than T/2, and the skipped grid points are counted. LockstepClock: no
// waiting; the loop starts the next cycle when the last one's TPDOs are in.
#pragma once

#include <cstdint>

#include "stewart/control/cycle_clock.hpp"

namespace stewart::linux_rt {

std::int64_t monotonicNs();

class WallClock final : public control::CycleClock {
 public:
  /// The first deadline is `first_deadline_ns` (e.g. now + T), then every `period_ns`.
  WallClock(std::int64_t period_ns, std::int64_t first_deadline_ns);
  control::CycleTiming next() override;
  bool lockstep() const override { return false; }
  std::uint64_t overruns() const { return overruns_; }

 private:
  std::int64_t period_ns_, t0_ns_, next_ns_;
  bool first_ = true;
  std::uint64_t overruns_ = 0;
};

class LockstepClock final : public control::CycleClock {
 public:
  control::CycleTiming next() override;
  bool lockstep() const override { return true; }
};

}  // namespace stewart::linux_rt
