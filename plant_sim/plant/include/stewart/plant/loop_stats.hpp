// The plant process's loop latency: how long each pass of its loop kept it away from the bus
// (from one wait's return to the next wait), and what ran in the longest pass. Time is passed in.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>

namespace stewart::plant {

/// What one pass of the loop did, and how long each part took [ns].
struct PassParts {
  std::int64_t frames_ns = 0;   ///< handling received frames (a SYNC's physics included)
  std::int64_t poll_ns = 0;     ///< the drives' timers and the realtime physics between frames
  std::int64_t publish_ns = 0;  ///< the truth on LCM
  std::int64_t release_ns = 0;  ///< bus timing: waiting for and releasing the drives' frames
  std::uint64_t frames = 0, syncs = 0;
  std::uint64_t substeps = 0;  ///< RK4 substeps integrated in the pass
  double physics_s = 0;        ///< plant time integrated in the pass [s]
};

class LoopStats {
 public:
  static constexpr std::int64_t kBucketNs = 50'000;  ///< histogram resolution: 50 us
  static constexpr std::size_t kBuckets = 20'000;    ///< up to 1 s; the last bucket holds the rest

  /// One pass that kept the loop busy for `busy_ns`.
  void record(std::int64_t busy_ns, const PassParts& parts) {
    ++passes_;
    const auto k = static_cast<std::size_t>(std::max<std::int64_t>(busy_ns, 0) / kBucketNs);
    ++hist_[std::min(k, kBuckets - 1)];
    if (busy_ns > max_ns_) {
      max_ns_ = busy_ns;
      max_parts_ = parts;
    }
  }
  std::uint64_t passes() const { return passes_; }
  std::int64_t maxNs() const { return max_ns_; }
  const PassParts& maxParts() const { return max_parts_; }
  /// The upper edge of the bucket holding quantile q of the passes [ns] (0 with none).
  std::int64_t quantileNs(double q) const {
    if (passes_ == 0) return 0;
    const auto need = static_cast<std::uint64_t>(q * static_cast<double>(passes_));
    std::uint64_t seen = 0;
    for (std::size_t k = 0; k < kBuckets; ++k) {
      seen += hist_[k];
      if (seen > need || seen == passes_)
        return std::min<std::int64_t>(static_cast<std::int64_t>(k + 1) * kBucketNs, max_ns_);
    }
    return max_ns_;
  }

 private:
  std::uint64_t passes_ = 0;
  std::int64_t max_ns_ = 0;
  PassParts max_parts_{};
  std::array<std::uint32_t, kBuckets> hist_{};
};

}  // namespace stewart::plant
