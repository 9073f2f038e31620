// The rules applied to each frame in file order: the first matching rule whose window is open
// and whose coin (probability, seeded) comes up acts; the others see nothing of that frame.
// With a bus bitrate, what leaves the rules goes onto the modelled bus (serveBus).
#include "stewart/faultbridge/bridge.hpp"

#include <algorithm>
#include <limits>

#include "stewart/can/busload.hpp"
#include "stewart/can/codec.hpp"

namespace stewart::faultbridge {
namespace {
constexpr std::size_t kDelayCapacity = 8192;
// Frames waiting for the modelled bus. A real node's queue is shorter (a Linux CAN device's
// txqueuelen is 10 by default); a frame beyond this is dropped and counted.
constexpr std::size_t kBusQueueCapacity = 1024;
constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();
// Frames the modelled bus carries per call before the bridge reads its inputs again: 16 frames
// are 1.0-2.2 ms of bus at 1 Mbit/s. Without a limit a bridge that cannot send a frame in its
// bit time (the TCG guest takes longer than a babbler's 65 us per send) caught up on ever longer
// backlogs and read nothing in between: the SYNC that closes a window was counted seconds late,
// and case 21's babbler ran for 7 s instead of its 10 SYNCs (105 376 frames, the plant starved
// of SYNCs from then on; docs/fault-bridge.md).
constexpr int kBusFramesPerServe = 16;
using A = config::FaultRule::Action;
using D = config::FaultRule::Direction;
}  // namespace

Bridge::Bridge(const config::FaultRules& rules, can::Transport& controller, can::Transport& plant,
               std::function<void(const Injection&)> on_injection)
    : rules_(rules),
      ctrl_(controller),
      plant_(plant),
      on_injection_(std::move(on_injection)),
      rng_(rules.seed) {
  delayed_.reserve(kDelayCapacity);
  for (int d = 0; d < 2; ++d) {
    last_[d].assign(0x800, can::Frame{});
    have_last_[d].assign(0x800, false);
  }
  next_inject_.assign(rules_.rules.size(), -1);
  stats_.applied.assign(rules_.rules.size(), 0);
  bus_ = rules_.bus_bitrate_bps > 0;
  bus_nominal_bps_ = rules_.bus_bitrate_bps;
  bus_data_bps_ = rules_.bus_data_bitrate_bps > 0 ? rules_.bus_data_bitrate_bps : bus_nominal_bps_;
  bus_queue_.reserve(kBusQueueCapacity);
  babbling_.assign(rules_.rules.size(), false);
}

bool Bridge::active(const config::FaultRule& r) const {
  return stats_.syncs >= r.from_sync && (r.until_sync < 0 || stats_.syncs < r.until_sync);
}

bool Bridge::matches(const config::FaultRule& r, bool to_plant, const can::Frame& f) const {
  if (r.action == A::kInject || f.error) return false;
  if (r.direction == D::kToPlant && !to_plant) return false;
  if (r.direction == D::kToController && to_plant) return false;
  return f.id >= r.id_lo && f.id <= r.id_hi && !f.extended && active(r);
}

void Bridge::send(bool to_plant, const can::Frame& f, std::int64_t now_ns, int rule) {
  if (!bus_ || f.error) {  // an error frame is the kernel's report to one side, not bus traffic
    transmit(to_plant, f);
    return;
  }
  if (bus_queue_.size() >= kBusQueueCapacity) {
    ++stats_.bus_overflow;
    return;
  }
  bus_queue_.push_back(Queued{now_ns, bus_order_++, to_plant, rule, f});
  stats_.bus_queue_max = std::max<std::uint64_t>(stats_.bus_queue_max, bus_queue_.size());
  serveBus(now_ns);
}

void Bridge::serveBus(std::int64_t now_ns) {
  if (!bus_) return;
  // A full-rate injection (a babbling idiot) has a frame waiting from its window's opening on,
  // and again the moment each of its frames has gone: it takes part in every arbitration.
  for (std::size_t k = 0; k < rules_.rules.size(); ++k) {
    const config::FaultRule& r = rules_.rules[k];
    if (!r.full_rate) continue;
    const bool open = active(r);
    if (open && !babbling_[k] && on_injection_)  // published once per window, counted per frame
      on_injection_(Injection{now_ns, static_cast<int>(k), r.direction == D::kToPlant, r.inject_id,
                              stats_.syncs});
    if (open && !babbling_[k]) next_inject_[k] = now_ns;  // waiting since
    babbling_[k] = open;
  }
  for (int carried = 0;; ++carried) {
    if (on_bus_) {
      if (bus_free_ns_ > now_ns || carried >= kBusFramesPerServe) return;
      on_bus_ = false;
      ++stats_.bus_frames;
      const int rule = on_bus_frame_.rule;
      if (rule >= 0 && rules_.rules[static_cast<std::size_t>(rule)].full_rate)
        ++stats_.applied[static_cast<std::size_t>(rule)];
      transmit(on_bus_frame_.to_plant, on_bus_frame_.f);
    }
    // The next arbitration: when the bus is free and a frame waits; the lowest identifier
    // wins, the earlier arrival among equal ones.
    std::int64_t start = kNever;
    for (const Queued& q : bus_queue_) start = std::min(start, q.since_ns);
    for (std::size_t k = 0; k < babbling_.size(); ++k)
      if (babbling_[k]) start = std::min(start, next_inject_[k]);
    if (start == kNever) return;
    start = std::max(start, bus_free_ns_);
    if (start > now_ns) return;
    std::size_t best = bus_queue_.size();
    for (std::size_t i = 0; i < bus_queue_.size(); ++i) {
      const Queued& q = bus_queue_[i];
      if (q.since_ns > start) continue;
      if (best == bus_queue_.size() || q.f.id < bus_queue_[best].f.id ||
          (q.f.id == bus_queue_[best].f.id && q.order < bus_queue_[best].order))
        best = i;
    }
    int babbler = -1;
    for (std::size_t k = 0; k < babbling_.size(); ++k) {
      const config::FaultRule& r = rules_.rules[k];
      if (!babbling_[k] || next_inject_[k] > start) continue;
      const bool beats_queue = best == bus_queue_.size() || r.inject_id < bus_queue_[best].f.id;
      if (beats_queue &&
          (babbler < 0 || r.inject_id < rules_.rules[static_cast<std::size_t>(babbler)].inject_id))
        babbler = static_cast<int>(k);
    }
    if (babbler >= 0) {
      const config::FaultRule& r = rules_.rules[static_cast<std::size_t>(babbler)];
      can::Frame f;
      f.id = r.inject_id;
      f.len = static_cast<std::uint8_t>(r.inject_data.size());
      for (std::size_t j = 0; j < r.inject_data.size(); ++j)
        f.data[j] = static_cast<std::uint8_t>(r.inject_data[j]);
      on_bus_frame_ = Queued{next_inject_[static_cast<std::size_t>(babbler)], 0,
                             r.direction == D::kToPlant, babbler, f};
    } else {
      on_bus_frame_ = bus_queue_[best];
      bus_queue_.erase(bus_queue_.begin() + static_cast<std::ptrdiff_t>(best));
    }
    const std::int64_t duration =
        can::frameTimeNs(on_bus_frame_.f, bus_nominal_bps_, bus_data_bps_);
    stats_.bus_wait_max_ns = std::max(stats_.bus_wait_max_ns, start - on_bus_frame_.since_ns);
    stats_.bus_busy_ns += duration;
    bus_free_ns_ = start + duration;
    on_bus_ = true;
    if (babbler >= 0) next_inject_[static_cast<std::size_t>(babbler)] = bus_free_ns_;
  }
}

void Bridge::transmit(bool to_plant, const can::Frame& f) {
  can::Transport& out = to_plant ? plant_ : ctrl_;
  if (out.send(f) == can::SendStatus::kOk) {
    ++stats_.forwarded[to_plant ? 0 : 1];
    if (!f.extended && !f.error && f.id < 0x800) {
      last_[to_plant][f.id] = f;
      have_last_[to_plant][f.id] = true;
    }
  } else {
    ++stats_.send_failures;
  }
}

void Bridge::applied(int rule, bool to_plant, std::uint32_t id, std::int64_t now_ns) {
  ++stats_.applied[static_cast<std::size_t>(rule)];
  if (on_injection_) on_injection_(Injection{now_ns, rule, to_plant, id, stats_.syncs});
}

void Bridge::onFrame(Side from, const can::Frame& in, std::int64_t now_ns) {
  const bool to_plant = from == Side::kController;
  ++stats_.received[to_plant ? 0 : 1];
  if (to_plant && !in.error && !in.rtr && !in.extended && in.id == can::cob::kSync) ++stats_.syncs;
  if (in.error) return;  // the kernel's error reports of one side are not frames of the other
  can::Frame f = in;
  for (std::size_t k = 0; k < rules_.rules.size(); ++k) {
    const config::FaultRule& r = rules_.rules[k];
    if (!matches(r, to_plant, f)) continue;
    if (r.probability < 1.0 &&
        std::uniform_real_distribution<double>(0.0, 1.0)(rng_) >= r.probability)
      continue;
    const int rule = static_cast<int>(k);
    switch (r.action) {
      case A::kDrop: applied(rule, to_plant, f.id, now_ns); return;
      case A::kDelay:
        applied(rule, to_plant, f.id, now_ns);
        if (delayed_.size() < kDelayCapacity) {
          delayed_.push_back({now_ns + r.delay_us * 1000, to_plant, f});
          return;
        }
        ++stats_.delay_overflow;  // forwarded at once, and counted
        break;
      case A::kDuplicate:
        applied(rule, to_plant, f.id, now_ns);
        send(to_plant, f, now_ns);
        break;
      case A::kHold:
        // A stale frame: the last one of this COB-ID goes out again instead of the new one.
        if (have_last_[to_plant][f.id]) {
          applied(rule, to_plant, f.id, now_ns);
          send(to_plant, last_[to_plant][f.id], now_ns);
          return;
        }
        break;
      case A::kCorrupt:
        applied(rule, to_plant, f.id, now_ns);
        for (std::size_t j = 0; j < r.bytes.size(); ++j) {
          const auto b = static_cast<std::size_t>(r.bytes[j]);
          if (b < f.len) f.data[b] = static_cast<std::uint8_t>(f.data[b] ^ r.xor_mask[j]);
        }
        break;
      case A::kDrift:
        // An encoder that drifts: the field's offset grows by counts_per_sync at each SYNC of
        // the window (the first SYNC gives one step), up to ramp_syncs steps, and stays there.
        if (static_cast<std::size_t>(r.drift_byte) + 4 <= f.len) {
          std::int64_t steps = stats_.syncs - r.from_sync + 1;
          if (r.drift_ramp_syncs > 0) steps = std::min(steps, r.drift_ramp_syncs);
          const auto b = static_cast<std::size_t>(r.drift_byte);
          // wraps as the counter does
          can::putLe32(
              f, b,
              can::getLe32(f, b) + static_cast<std::uint32_t>(steps * r.drift_counts_per_sync));
          applied(rule, to_plant, f.id, now_ns);
        }
        break;
      case A::kTruncate:
        applied(rule, to_plant, f.id, now_ns);
        f.len = static_cast<std::uint8_t>(std::min<int>(r.dlc, f.fd ? 64 : 8));
        break;
      case A::kFlags:
        applied(rule, to_plant, f.id, now_ns);
        if (r.rtr) f.rtr = true;
        if (r.extended) f.extended = true;
        if (r.fd) f.fd = true;
        break;
      case A::kReorder:
        // Held back until the next frame this way has gone out (a swap), at the latest
        // max_hold_us later; one frame at a time per direction.
        if (!holding_[to_plant]) {
          applied(rule, to_plant, f.id, now_ns);
          held_[to_plant] = f;
          holding_[to_plant] = true;
          held_due_ns_[to_plant] = now_ns + r.max_hold_us * 1000;
          return;
        }
        break;
      case A::kInject: break;
    }
    break;  // one rule per frame
  }
  send(to_plant, f, now_ns);
  if (holding_[to_plant]) {
    holding_[to_plant] = false;
    send(to_plant, held_[to_plant], now_ns);
  }
}

void Bridge::poll(std::int64_t now_ns) {
  // Delayed frames in the order they fall due (stable for equal times: their arrival order).
  std::stable_sort(delayed_.begin(), delayed_.end(),
                   [](const Pending& a, const Pending& b) { return a.due_ns < b.due_ns; });
  std::size_t n = 0;
  while (n < delayed_.size() && delayed_[n].due_ns <= now_ns) {
    send(delayed_[n].to_plant, delayed_[n].f, now_ns);
    ++n;
  }
  delayed_.erase(delayed_.begin(), delayed_.begin() + static_cast<std::ptrdiff_t>(n));
  for (int d = 0; d < 2; ++d) {
    if (holding_[d] && held_due_ns_[d] <= now_ns) {
      holding_[d] = false;
      send(d != 0, held_[d], now_ns);
    }
  }
  for (std::size_t k = 0; k < rules_.rules.size(); ++k) {
    const config::FaultRule& r = rules_.rules[k];
    if (r.action != A::kInject || r.full_rate) continue;  // full rate: serveBus
    if (!active(r)) {
      next_inject_[k] = -1;
      continue;
    }
    const auto period_ns = static_cast<std::int64_t>(1e9 / r.rate_hz);
    if (next_inject_[k] < 0) next_inject_[k] = now_ns;
    if (now_ns - next_inject_[k] > 10 * period_ns) next_inject_[k] = now_ns;  // no bursts
    while (next_inject_[k] <= now_ns) {
      can::Frame f;
      f.id = r.inject_id;
      f.error = r.inject_error;
      f.len = static_cast<std::uint8_t>(r.inject_data.size());
      for (std::size_t j = 0; j < r.inject_data.size(); ++j)
        f.data[j] = static_cast<std::uint8_t>(r.inject_data[j]);
      const bool to_plant = r.direction == D::kToPlant;
      applied(static_cast<int>(k), to_plant, f.id, now_ns);
      send(to_plant, f, now_ns, static_cast<int>(k));
      next_inject_[k] += period_ns;
    }
  }
  serveBus(now_ns);
}

std::int64_t Bridge::nextDeadline() const {
  std::int64_t t = kNever;
  for (const Pending& p : delayed_) t = std::min(t, p.due_ns);
  for (int d = 0; d < 2; ++d)
    if (holding_[d]) t = std::min(t, held_due_ns_[d]);
  for (std::size_t k = 0; k < rules_.rules.size(); ++k)
    if (rules_.rules[k].action == A::kInject && !rules_.rules[k].full_rate && next_inject_[k] >= 0)
      t = std::min(t, next_inject_[k]);
  if (on_bus_) {
    t = std::min(t, bus_free_ns_);
  } else {
    for (const Queued& q : bus_queue_) t = std::min(t, std::max(q.since_ns, bus_free_ns_));
    for (std::size_t k = 0; k < babbling_.size(); ++k)
      if (babbling_[k]) t = std::min(t, std::max(next_inject_[k], bus_free_ns_));
  }
  return t;
}

std::array<std::uint64_t, 2> Bridge::pending() const {
  std::array<std::uint64_t, 2> n{0, 0};
  for (const Pending& p : delayed_) ++n[p.to_plant ? 0 : 1];
  for (int d = 0; d < 2; ++d)
    if (holding_[d]) ++n[d != 0 ? 0 : 1];  // holding_ is indexed by to_plant
  for (const Queued& q : bus_queue_)
    if (q.rule < 0) ++n[q.to_plant ? 0 : 1];
  if (on_bus_ && on_bus_frame_.rule < 0) ++n[on_bus_frame_.to_plant ? 0 : 1];
  return n;
}

}  // namespace stewart::faultbridge
