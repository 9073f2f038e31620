// Bit timing for a bus that has none (vcan): every frame sent through it is held back until a
// real bus at the configured bitrate would have finished transmitting it, frames serialized one
// after another (worst-case length with stuff bits, can_protocol/spec.md "Bus budget").
#pragma once

#include <array>
#include <cstdint>

#include "stewart/can/transport.hpp"
#include "stewart/config/config.hpp"

namespace stewart::plant {

/// Worst-case transmission time of `f` on `bus` [ns] (classic: (55 + 10 n) bits at the nominal
/// rate; FD with BRS: arbitration at the nominal, data phase at the data rate).
std::int64_t frameTimeNs(const can::Frame& f, const config::BusConfig& bus);

struct BusTimingStats {
  std::uint64_t frames = 0;
  std::uint64_t overflow = 0;    ///< frames refused because the queue was full
  std::int64_t late_max_ns = 0;  ///< largest lateness: return of the send - release time
  double late_sum_ns = 0;
  static constexpr std::size_t kBuckets = 4096;  ///< 1 us buckets; the last one holds the rest
  std::array<std::uint32_t, kBuckets> late_us_histogram{};
  /// Quantile q of the lateness [us] (bucket resolution 1 us).
  double lateQuantileUs(double q) const;
};

class BusTimedTransport final : public can::Transport {
 public:
  /// The clock the lateness is read on [ns], the same as pump()'s; without one a frame's
  /// lateness is pump()'s time minus its release time.
  using Clock = std::int64_t (*)();

  /// `clock` is read after each send returns, so that a frame's lateness includes the send
  /// itself (the kernel timestamps a vcan frame inside the write, before it returns).
  BusTimedTransport(can::Transport& inner, const config::BusConfig& bus, Clock clock = nullptr)
      : inner_(inner), bus_(bus), clock_(clock) {}

  /// The time the next send() is requested at: the reception time of the frame being handled.
  void setNow(std::int64_t now_ns) { now_ns_ = now_ns; }
  /// Queues the frame; it goes out at its release time (pump()).
  can::SendStatus send(const can::Frame& frame) override;
  can::ReceiveStatus receive(can::Frame& out, std::chrono::nanoseconds timeout) override {
    return inner_.receive(out, timeout);
  }
  can::TransportStats stats() const override { return inner_.stats(); }

  /// Sends every queued frame whose release time is at or before `now_ns`.
  void pump(std::int64_t now_ns);
  /// Release time of the next queued frame, or INT64_MAX.
  std::int64_t nextRelease() const;
  const BusTimingStats& timingStats() const { return stats_; }

 private:
  struct Item {
    std::int64_t release_ns;
    can::Frame frame;
  };
  can::Transport& inner_;
  config::BusConfig bus_;
  Clock clock_;
  std::array<Item, 256> queue_{};
  std::size_t head_ = 0, size_ = 0;
  std::int64_t now_ns_ = 0, bus_free_ns_ = 0;
  BusTimingStats stats_;
};

}  // namespace stewart::plant
