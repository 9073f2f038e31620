// How long a fuzz driver runs: up to a number of executions (seeded: the same inputs on every
// machine), a wall time, or both (whichever ends first); with neither, a default time.
#pragma once

#include <chrono>

namespace stewart::fuzz {

class RunBudget {
 public:
  /// `max_executions` < 0 and `seconds` < 0: not given; both not given: `default_seconds`.
  RunBudget(long long max_executions, double seconds, double default_seconds)
      : max_(max_executions),
        seconds_(seconds < 0 && max_executions < 0 ? default_seconds : seconds),
        start_(std::chrono::steady_clock::now()),
        end_(start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                          std::chrono::duration<double>(seconds_ < 0 ? 0.0 : seconds_))) {}

  /// Below the execution count (the inner loop's test, no clock read).
  bool belowCount(long long executions) const { return max_ < 0 || executions < max_; }
  /// Below the count and within the time (the outer loop's test).
  bool more(long long executions) const {
    return belowCount(executions) && (seconds_ < 0 || std::chrono::steady_clock::now() < end_);
  }
  double elapsedS() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  long long max_;
  double seconds_;
  std::chrono::steady_clock::time_point start_, end_;
};

}  // namespace stewart::fuzz
