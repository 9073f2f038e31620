#include "stewart/control/supervisor.hpp"

#include <algorithm>
#include <cmath>

namespace stewart::control {

const char* faultName(std::uint16_t bit) {
  switch (bit) {
    case fault::kMissingTpdo: return "missing TPDO";
    case fault::kImplausiblePosition: return "implausible position";
    case fault::kStalePosition: return "stale position";
    case fault::kFkFailed: return "forward kinematics failed";
    case fault::kHeartbeatLost: return "drive heartbeat lost";
    case fault::kEmcy: return "EMCY";
    case fault::kStrokeLimit: return "stroke limit";
    case fault::kForceLimit: return "force limit";
    case fault::kDriveNmt: return "drive left operational";
    case fault::kForeignSync: return "foreign SYNC";
    case fault::kConflictingTpdo: return "conflicting TPDO";
    case fault::kDriveDisabled: return "drive left operation enabled";
    case fault::kBusDown: return "CAN bus down";
    case fault::kTxRefused: return "frames not sent";
    default: return "?";
  }
}

Supervisor::Supervisor(const SupervisorConfig& config, const Vec6& min_length_m,
                       const Vec6& max_length_m)
    : cfg_(config), min_(min_length_m), max_(max_length_m) {
  ring_.resize(static_cast<std::size_t>(std::max(1, cfg_.record_cycles)));
}

SupervisorVerdict Supervisor::step(std::int64_t cycle, const SupervisorInput& in) {
  std::uint16_t f = 0;
  const bool positions = in.tpdo_missing == 0;
  if (in.tpdo_missing) f |= fault::kMissingTpdo;
  if (in.heartbeat_lost) f |= fault::kHeartbeatLost;
  if (in.emcy) f |= fault::kEmcy;
  if (in.nmt_lost) f |= fault::kDriveNmt;
  if (in.foreign_sync) f |= fault::kForeignSync;
  if (in.tpdo_conflict) f |= fault::kConflictingTpdo;
  if (in.drive_disabled) f |= fault::kDriveDisabled;
  if (in.bus_down) f |= fault::kBusDown;
  if (in.tx_refused) f |= fault::kTxRefused;
  if (!in.fk_ok) f |= fault::kFkFailed;
  if (in.force_saturated) f |= fault::kForceLimit;
  const MeasurementDoubt doubted = doubt(in);
  frozen_under_reference_ = doubted.frozen_under_reference;
  if (positions) {
    bool inside = true;
    for (int i = 0; i < 6; ++i) {
      const bool out = in.L_m(i) < min_(i) || in.L_m(i) > max_(i);
      inside = inside && !out;
      if (!out) {  // back inside: the limits are the limits again for this leg
        return_min_(i) = std::max(return_min_(i), min_(i));
        return_max_(i) = std::min(return_max_(i), max_(i));
        continue;
      }
      if (return_cycles_ > 0) {
        // The way back: no further out than the furthest-in length since the reset, plus the
        // tolerance; the bound follows the leg inwards.
        if (in.L_m(i) < min_(i))
          return_min_(i) = std::max(return_min_(i), in.L_m(i) - return_tolerance_m_);
        else
          return_max_(i) = std::min(return_max_(i), in.L_m(i) + return_tolerance_m_);
        if (in.L_m(i) >= return_min_(i) && in.L_m(i) <= return_max_(i)) continue;
      }
      f |= fault::kStrokeLimit;
    }
    if (inside) return_cycles_ = 0;
    if (in.prediction_valid) {
      if (doubted.implausible) f |= fault::kImplausiblePosition;
      // A count frozen while the leg should move: by the prediction, or by the reference. The
      // prediction alone is not enough with a disturbance observer: a frozen count reads as a
      // disturbance stopping the leg, the observer takes it up within a few periods and its
      // prediction stops moving, while the law, asked for w - d, pushes the leg harder (a frozen
      // encoder on the circle was caught 9 cycles later, after 5 mm instead of 0.4 mm); the
      // reference's witness is doubt()'s frozen_under_reference.
      bool stale = false;
      for (int i = 0; i < 6; ++i) {
        const bool frozen = have_last_ && in.L_m(i) == last_L_(i);
        const bool should_move = std::abs(in.L_predicted_m(i) - last_L_(i)) > cfg_.stale_motion_m ||
                                 ((doubted.frozen_under_reference >> i) & 1u) != 0;
        stale_count_[i] = frozen && should_move ? stale_count_[i] + 1 : 0;
        stale = stale || stale_count_[i] > 0;
      }
      if (stale) f |= fault::kStalePosition;
      last_ref_ = in.L_reference_m;
      have_last_ref_ = true;
    } else {
      have_last_ref_ = false;
    }
    last_L_ = in.L_m;
    have_last_ = true;
  }
  if (return_cycles_ > 0) --return_cycles_;
  verdict_.triggered_now = false;
  for (int k = 0; k < fault::kKinds; ++k) {
    const auto bit = static_cast<std::uint16_t>(1u << k);
    count_[k] = (f & bit) ? count_[k] + 1 : 0;
    if (!verdict_.react && count_[k] >= cfg_.cycles[k]) {
      verdict_.react = true;
      verdict_.triggered_now = true;
      verdict_.cause = bit;
      verdict_.latched_cycle = cycle;
    }
  }
  verdict_.faults = f;
  last_faults_ = f;
  FaultRecordEntry& e = ring_[(head_ + size_) % ring_.size()];
  e = FaultRecordEntry{cycle, f, in.L_m, in.L_predicted_m};
  if (size_ < ring_.size())
    ++size_;
  else
    head_ = (head_ + 1) % ring_.size();
  return verdict_;
}

MeasurementDoubt Supervisor::doubt(const SupervisorInput& in) const {
  MeasurementDoubt d;
  if (in.tpdo_missing != 0 || !in.prediction_valid) return d;
  for (int i = 0; i < 6; ++i) {
    const auto bit = static_cast<std::uint8_t>(1u << i);
    if (std::abs(in.L_m(i) - in.L_predicted_m(i)) > cfg_.max_prediction_error_m)
      d.implausible |= bit;
    // (A healthy leg follows its reference to within a tracking error that changes by far less
    // than stale_reference_motion_m per cycle, so a reference moving that much moves the count.)
    if (have_last_ && in.L_m(i) == last_L_(i) && have_last_ref_ &&
        std::abs(in.L_reference_m(i) - last_ref_(i)) > cfg_.stale_reference_motion_m)
      d.frozen_under_reference |= bit;
  }
  return d;
}

bool Supervisor::reset() {
  if (last_faults_ != 0) return false;
  return_cycles_ = 0;
  verdict_ = SupervisorVerdict{};
  std::fill(std::begin(count_), std::end(count_), 0);
  std::fill(std::begin(stale_count_), std::end(stale_count_), 0);
  have_last_ref_ = false;
  frozen_under_reference_ = 0;
  return true;
}

bool Supervisor::resetForReturn(const Vec6& L_m, double tolerance_m, int cycles) {
  if ((last_faults_ & ~fault::kStrokeLimit) != 0) return false;
  last_faults_ = 0;
  reset();
  return_cycles_ = std::max(0, cycles);
  return_tolerance_m_ = tolerance_m;
  for (int i = 0; i < 6; ++i) {  // legs inside keep their limits
    return_min_(i) = L_m(i) < min_(i) ? L_m(i) - tolerance_m : min_(i);
    return_max_(i) = L_m(i) > max_(i) ? L_m(i) + tolerance_m : max_(i);
  }
  return true;
}

std::size_t Supervisor::record(FaultRecordEntry* out, std::size_t capacity) const {
  const std::size_t n = std::min(capacity, size_);
  for (std::size_t i = 0; i < n; ++i) out[i] = ring_[(head_ + size_ - n + i) % ring_.size()];
  return n;
}

}  // namespace stewart::control
