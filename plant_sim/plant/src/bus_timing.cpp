#include "stewart/plant/bus_timing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "stewart/can/busload.hpp"

namespace stewart::plant {

std::int64_t frameTimeNs(const can::Frame& f, const config::BusConfig& bus) {
  return can::frameTimeNs(f, bus.nominal_bitrate_bps, bus.data_bitrate_bps);
}

can::SendStatus BusTimedTransport::send(const can::Frame& frame) {
  if (size_ == queue_.size()) {
    ++stats_.overflow;
    return can::SendStatus::kBufferFull;
  }
  const std::int64_t start = std::max(now_ns_, bus_free_ns_);
  bus_free_ns_ = start + frameTimeNs(frame, bus_);
  queue_[(head_ + size_) % queue_.size()] = Item{bus_free_ns_, frame};
  ++size_;
  return can::SendStatus::kOk;
}

void BusTimedTransport::pump(std::int64_t now_ns) {
  while (size_ > 0 && queue_[head_].release_ns <= now_ns) {
    const Item& it = queue_[head_];
    inner_.send(it.frame);
    const std::int64_t late = (clock_ ? clock_() : now_ns) - it.release_ns;
    ++stats_.frames;
    stats_.late_max_ns = std::max(stats_.late_max_ns, late);
    stats_.late_sum_ns += static_cast<double>(late);
    const auto bucket = static_cast<std::size_t>(std::max<std::int64_t>(0, late / 1000));
    ++stats_.late_us_histogram[std::min(bucket, BusTimingStats::kBuckets - 1)];
    head_ = (head_ + 1) % queue_.size();
    --size_;
  }
}

double BusTimingStats::lateQuantileUs(double q) const {
  if (frames == 0) return 0.0;
  const double want = q * static_cast<double>(frames);
  double seen = 0;
  for (std::size_t b = 0; b < kBuckets; ++b) {
    seen += late_us_histogram[b];
    if (seen >= want) return static_cast<double>(b + 1);  // upper edge of the bucket
  }
  return static_cast<double>(kBuckets);
}

std::int64_t BusTimedTransport::nextRelease() const {
  return size_ > 0 ? queue_[head_].release_ns : std::numeric_limits<std::int64_t>::max();
}

}  // namespace stewart::plant
