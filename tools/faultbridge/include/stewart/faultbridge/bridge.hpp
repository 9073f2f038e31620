// stewart-faultbridge's core: joins the controller's and the plant's CAN interfaces, forwards
// every frame both ways, and applies the rules of a fault file (drop, delay, duplicate, hold,
// corrupt, truncate, flags, inject, reorder, drift) in a SYNC-counted window; with a bus bitrate it
// is also the one bus both sides share (arbitration by identifier, worst-case bit times). Written
// against can::Transport; time is passed in (CLOCK_MONOTONIC ns). docs/fault-bridge.md describes
// the rules.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "stewart/can/transport.hpp"
#include "stewart/config/config.hpp"

namespace stewart::faultbridge {

enum class Side : std::uint8_t { kController, kPlant };  ///< where a frame came in

/// One application of a rule (published on LCM as fault_injection_t).
struct Injection {
  std::int64_t t_ns = 0;  ///< CLOCK_MONOTONIC [ns]
  int rule = 0;           ///< index in the rules file
  bool to_plant = false;  ///< the direction of the affected frame
  std::uint32_t cob_id = 0;
  std::int64_t sync = 0;  ///< SYNCs the bridge had seen
};

struct BridgeStats {
  std::uint64_t received[2] = {0, 0};   ///< by Side
  std::uint64_t forwarded[2] = {0, 0};  ///< by Side the frame came from
  std::uint64_t send_failures = 0, delay_overflow = 0;
  std::int64_t syncs = 0;              ///< SYNCs from the controller side
  std::vector<std::uint64_t> applied;  ///< per rule
  // The modelled bus (FaultRules::bus_bitrate_bps > 0):
  std::uint64_t bus_frames = 0;      ///< frames it carried (forwarded and injected)
  std::uint64_t bus_overflow = 0;    ///< frames dropped: its queue was full
  std::int64_t bus_busy_ns = 0;      ///< time it was transmitting
  std::int64_t bus_wait_max_ns = 0;  ///< longest a frame waited for it (arbitration lost)
  std::uint64_t bus_queue_max = 0;   ///< most frames waiting at once
};

class Bridge {
 public:
  /// `controller` and `plant` are the two interfaces; `on_injection` is called for each rule
  /// application (may be empty).
  Bridge(const config::FaultRules& rules, can::Transport& controller, can::Transport& plant,
         std::function<void(const Injection&)> on_injection = {});

  /// A frame received on `from`: the rules, then forwarded to the other side (or held back).
  void onFrame(Side from, const can::Frame& f, std::int64_t now_ns);
  /// Delayed frames and injections that are due.
  void poll(std::int64_t now_ns);
  /// The earliest time poll() has something to do [ns] (INT64_MAX: nothing).
  std::int64_t nextDeadline() const;
  const BridgeStats& stats() const { return stats_; }
  /// Frames received and not yet forwarded, by the side they go to (0: the plant, 1: the
  /// controller): delayed, held for a reorder, or waiting for the modelled bus.
  std::array<std::uint64_t, 2> pending() const;

 private:
  bool active(const config::FaultRule& r) const;
  bool matches(const config::FaultRule& r, bool to_plant, const can::Frame& f) const;
  /// Out to a side: at once, or onto the modelled bus (queued at `now_ns`, `rule` >= 0 for an
  /// injection, counted when it is carried).
  void send(bool to_plant, const can::Frame& f, std::int64_t now_ns, int rule = -1);
  void transmit(bool to_plant, const can::Frame& f);
  void applied(int rule, bool to_plant, std::uint32_t id, std::int64_t now_ns);
  /// The modelled bus up to `now_ns`: ends the frame on the bus, arbitrates the next.
  void serveBus(std::int64_t now_ns);

  config::FaultRules rules_;
  can::Transport& ctrl_;
  can::Transport& plant_;
  std::function<void(const Injection&)> on_injection_;
  std::mt19937_64 rng_;
  struct Pending {
    std::int64_t due_ns;
    bool to_plant;
    can::Frame f;
  };
  std::vector<Pending> delayed_;     ///< capacity fixed at construction
  std::vector<can::Frame> last_[2];  ///< last forwarded frame per COB-ID, by direction
  std::vector<bool> have_last_[2];
  std::vector<std::int64_t> next_inject_;  ///< per rule; < 0: not started
  /// reorder: a frame held back per direction, sent after the next frame that way (or when
  /// held_due_ns_ has passed)
  can::Frame held_[2]{};
  bool holding_[2] = {false, false};
  std::int64_t held_due_ns_[2] = {0, 0};
  // The modelled bus: frames waiting (capacity fixed at construction), the one on the bus.
  struct Queued {
    std::int64_t since_ns;
    std::uint64_t order;  ///< arrival order: ties of identifier go to the earlier
    bool to_plant;
    int rule;  ///< an injection's rule, else -1
    can::Frame f;
  };
  bool bus_ = false;
  double bus_nominal_bps_ = 0, bus_data_bps_ = 0;
  std::vector<Queued> bus_queue_;
  std::uint64_t bus_order_ = 0;
  bool on_bus_ = false;
  Queued on_bus_frame_{};
  std::int64_t bus_free_ns_ = 0;  ///< the end of the last transmission
  std::vector<bool> babbling_;    ///< per full-rate rule: its window was open at the last check
  BridgeStats stats_;
};

}  // namespace stewart::faultbridge
