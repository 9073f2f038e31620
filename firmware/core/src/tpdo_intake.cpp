// The controller's TPDO1 intake and the judgement of each frame (tpdo_intake.hpp).
#include "stewart/controller/tpdo_intake.hpp"

#include <algorithm>
#include <cmath>

namespace stewart::controller {

TpdoIntake::TpdoIntake(std::uint32_t period_us, int missing_tpdo_cycles,
                       double encoder_resolution_m, const config::LegConfig& legs)
    : half_period_ns_(static_cast<std::int64_t>(period_us) * 500),
      resolution_m_(encoder_resolution_m),
      zero_length_m_(legs.zero_length_m) {
  missed_window_mask_ =
      static_cast<std::uint8_t>((1u << std::clamp(missing_tpdo_cycles + 1, 1, 8)) - 1u);
}

void TpdoIntake::onSync() {
  for (auto& n : nodes_) n.in = false;
  for (auto& e : expect_) e.judge_first = false;
}

std::uint8_t TpdoIntake::expectLateAnswers(bool law_runs, const Vec6& prediction_m) {
  // Taken as this cycle's, a late answer completed the cycle with a length one period old next
  // to five new ones: on the legs it names the law ran a period behind and commanded the force
  // limit (docs/stalls.md). A fresh frame is taken for a late one only when it lies more than
  // 2 r from its prediction, twice the worst of the last cycle.
  std::uint8_t unjudged = 0;
  const bool judge = law_runs && law_ran_;
  law_ran_ = false;
  if (!judge) return unjudged;
  const double q = resolution_m_;
  const double separation = 4.0 * std::max(law_residual_m_, q);
  for (int n = 1; n <= 6; ++n) {
    const int i = n - 1;
    const auto k = static_cast<std::size_t>(i);
    if (((law_missing_ >> i) & 1u) == 0 || nodes_[k].frames != frames_seen_[k]) continue;
    if (law_residual_m_ < 0.0 || std::abs(prediction_m(i) - L_law_last_(i)) <= separation) {
      unjudged |= static_cast<std::uint8_t>(1u << i);
      continue;
    }
    const double zero = zero_length_m_(i);
    expectAfterMiss(n, (L_law_last_(i) - zero) / q, (prediction_m(i) - zero) / q);
  }
  return unjudged;
}

void TpdoIntake::lawRan(const Vec6& L_law_m, const Vec6& L_measured_m, const Vec6& L_pred_m,
                        std::uint8_t missing) {
  // (r unknown with all six missing: an older cycle's would not do, after a stall the carried
  // estimate is far worse than the prediction before it, and a fresh frame was taken for a late
  // one.)
  double residual = -1.0;
  for (int i = 0; i < 6; ++i)
    if (((missing >> i) & 1u) == 0)
      residual = std::max(residual, std::abs(L_measured_m(i) - L_pred_m(i)));
  law_ran_ = true;
  law_residual_m_ = residual;
  law_missing_ = missing;
  L_law_last_ = L_law_m;
}

void TpdoIntake::expectAfterMiss(int node, double late_position, double fresh_position) {
  Expectation& e = expect_[static_cast<std::size_t>(node - 1)];
  e.judge_first = true;
  e.late_position = late_position;
  e.fresh_position = fresh_position;
}

void TpdoIntake::onTpdo1(const can::Tpdo1& t, std::int64_t now_ns) {
  TpdoNode& d = nodes_[t.node - 1u];
  Expectation& e = expect_[t.node - 1u];
  const bool late_answer =
      e.judge_first && !d.in &&
      std::abs(t.position - e.late_position) < std::abs(t.position - e.fresh_position);
  e.judge_first = false;
  if (late_answer) {
    // The answer to the last SYNC, after this one: not this cycle's length.
    ++d.frames;
    ++counters_.late;
    return;
  }
  const bool same = t.statusword == d.statusword && t.position == d.position;
  const bool soon = now_ns - d.arrival_ns < half_period_ns_;
  if (same && (d.in || soon)) {
    ++counters_.duplicates;
  } else {
    ++d.frames;
    if (d.in) ++counters_.conflicts;
  }
  d.in = true;
  d.arrival_ns = now_ns;
  d.statusword = t.statusword;
  d.position = t.position;
}

bool TpdoIntake::allIn() const {
  return std::all_of(nodes_.begin(), nodes_.end(), [](const TpdoNode& n) { return n.in; });
}

double TpdoIntake::lengthM(int node) const {
  const auto k = static_cast<std::size_t>(node - 1);
  return zero_length_m_(node - 1) + nodes_[k].position * resolution_m_;
}

std::uint8_t TpdoIntake::closeCycle() {
  std::uint8_t conflict = 0;
  for (std::size_t i = 0; i < 6; ++i) {
    const auto received = static_cast<int>(nodes_[i].frames - frames_seen_[i]);
    frames_seen_[i] = nodes_[i].frames;
    std::uint8_t& missed = missed_[i];
    missed = static_cast<std::uint8_t>((missed << 1) & missed_window_mask_);
    if (received == 0) missed |= 1;
    for (int extra = received - 1; extra > 0; --extra) {
      if (missed == 0) {
        conflict |= static_cast<std::uint8_t>(1u << i);
        break;
      }
      missed &= static_cast<std::uint8_t>(missed - 1);  // one miss made up for
    }
  }
  return conflict;
}

}  // namespace stewart::controller
