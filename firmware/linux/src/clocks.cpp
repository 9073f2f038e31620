#include "stewart/linux/clocks.hpp"

#include <algorithm>
#include <cerrno>
#include <ctime>

namespace stewart::linux_rt {

WallClock::WallClock(std::int64_t period_ns, std::int64_t first_deadline_ns)
    : period_ns_(period_ns), t0_ns_(first_deadline_ns), next_ns_(first_deadline_ns) {}

control::CycleTiming WallClock::next() {
  control::CycleTiming t;
  if (!first_) {
    // The next grid point after the last deadline, unless it has passed (the last cycle overran)
    // or lies closer than T/2 to the last cycle's start (it woke very late): then the first grid
    // point at or after both, and the skipped ones are counted as overruns.
    const std::int64_t now = monotonicNs();
    std::int64_t k = (next_ns_ - t0_ns_) / period_ns_ + 1;
    const std::int64_t earliest = std::max(now, last_start_ns_ + period_ns_ / 2);
    const std::int64_t k_min = (earliest - t0_ns_ + period_ns_ - 1) / period_ns_;
    if (k_min > k) {
      t.skipped = static_cast<std::uint32_t>(k_min - k);
      overruns_ += t.skipped;
      k = k_min;
    }
    next_ns_ = t0_ns_ + k * period_ns_;
  }
  first_ = false;
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(next_ns_ / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(next_ns_ % 1'000'000'000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
  t.deadline_ns = next_ns_;
  t.start_ns = monotonicNs();
  t.lateness_ns = t.start_ns - t.deadline_ns;
  last_start_ns_ = t.start_ns;
  return t;
}

control::CycleTiming LockstepClock::next() {
  if (min_spacing_ns_ > 0 && last_ns_ != 0) {
    const std::int64_t at = last_ns_ + min_spacing_ns_;
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(at / 1'000'000'000);
    ts.tv_nsec = static_cast<long>(at % 1'000'000'000);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  }
  control::CycleTiming t;
  t.start_ns = t.deadline_ns = monotonicNs();
  last_ns_ = t.start_ns;
  return t;
}

}  // namespace stewart::linux_rt
