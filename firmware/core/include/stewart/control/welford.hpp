// Running mean and standard deviation in constant memory (Welford's algorithm), for the loop
// statistics of the controller (period and execution time per tick). No allocation.
#pragma once

#include <cmath>
#include <cstdint>

namespace stewart::control {

class Welford {
 public:
  void add(double x) {
    ++n_;
    const double d = x - mean_;
    mean_ += d / static_cast<double>(n_);
    m2_ += d * (x - mean_);
  }
  std::uint64_t count() const { return n_; }
  double mean() const { return mean_; }
  /// Sample standard deviation (n - 1); 0 below two samples.
  double stddev() const { return n_ > 1 ? std::sqrt(m2_ / static_cast<double>(n_ - 1)) : 0.0; }

 private:
  std::uint64_t n_ = 0;
  double mean_ = 0, m2_ = 0;
};

}  // namespace stewart::control
