// The two clocks of the controller on Linux. WallClock: CLOCK_MONOTONIC absolute deadlines on a
// fixed grid t0 + k T (clock_nanosleep TIMER_ABSTIME). It never catches up: when the next grid
// point has passed (the last cycle overran) or lies closer than T/2 to the last cycle's start
// (it woke very late), the next deadline is the first grid point after both, so no two cycles
// start closer than T/2, and the skipped grid points are counted. A cycle may work longer than
// T/2 without a skip, as long as it ends before the next grid point. LockstepClock: no
// waiting; the loop starts the next cycle when the last one's TPDOs are in.
#pragma once

#include <cstdint>

#include "stewart/cli/process.hpp"
#include "stewart/control/cycle_clock.hpp"

namespace stewart::linux_rt {

using cli::monotonicNs;  // CLOCK_MONOTONIC [ns], the one definition (stewart/cli/process.hpp)

class WallClock final : public control::CycleClock {
 public:
  /// The first deadline is `first_deadline_ns` (e.g. now + T), then every `period_ns`.
  WallClock(std::int64_t period_ns, std::int64_t first_deadline_ns);
  control::CycleTiming next() override;
  bool lockstep() const override { return false; }
  std::uint64_t overruns() const { return overruns_; }

 private:
  std::int64_t period_ns_, t0_ns_, next_ns_, last_start_ns_ = 0;
  bool first_ = true;
  std::uint64_t overruns_ = 0;
};

/// SYNC k+1 as soon as cycle k is done, but not sooner than `min_spacing_ns` after SYNC k (0:
/// no floor): a pace for the consumers of the rig's telemetry, e.g. a logger in a slow guest.
class LockstepClock final : public control::CycleClock {
 public:
  explicit LockstepClock(std::int64_t min_spacing_ns = 0) : min_spacing_ns_(min_spacing_ns) {}
  control::CycleTiming next() override;
  bool lockstep() const override { return true; }

 private:
  std::int64_t min_spacing_ns_, last_ns_ = 0;
};

}  // namespace stewart::linux_rt
