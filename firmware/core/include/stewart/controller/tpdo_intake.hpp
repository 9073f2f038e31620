// The controller's TPDO1 intake: each cycle's statusword and position of the six drives, and the
// judgement of every TPDO1 that arrives: this cycle's answer, a duplicate, a second frame with
// other data (a conflict), or the late answer to the last SYNC, which a TPDO cannot say it is (it
// carries no SYNC counter), so its position tells, against what the law ran on and predicts.
// Portable: time is passed in, nothing allocates.
#pragma once

#include <array>
#include <cstdint>

#include "stewart/can/messages.hpp"
#include "stewart/config/config.hpp"

namespace stewart::controller {

using model::Vec6;

/// One node's TPDO1 as the current cycle knows it.
struct TpdoNode {
  bool in = false;               ///< this cycle's TPDO1 received
  std::int64_t arrival_ns = 0;   ///< when the last one taken arrived
  std::uint16_t statusword = 0;  ///< 0x6041 of the last one taken
  std::int32_t position = 0;     ///< 0x6064 of the last one taken [increments]
  /// TPDO1s received since the start, not counting same-data duplicates within a cycle (one per
  /// SYNC is the protocol: closeCycle compares them with the SYNCs).
  std::uint32_t frames = 0;
};

/// What the intake saw that the protocol does not send (docs/controller.md, bus anomalies).
struct TpdoCounters {
  std::uint64_t duplicates = 0;  ///< a second TPDO1 of a node in a cycle, same data
  std::uint64_t conflicts = 0;   ///< a second TPDO1 of a node in a cycle, other data
  /// A node's late answer to the last SYNC that came after this one (judged by its position): it
  /// made up for that miss and was not taken as this cycle's.
  std::uint64_t late = 0;
};

class TpdoIntake {
 public:
  /// `period_us`: the SYNC period the drives were given (0x1006) [us]; `missing_tpdo_cycles`:
  /// the supervisor's tolerance of a missing TPDO1 [cycles] (a frame may be that late, plus one);
  /// `encoder_resolution_m` and `legs.zero_length_m` turn counts into lengths.
  TpdoIntake(std::uint32_t period_us, int missing_tpdo_cycles, double encoder_resolution_m,
             const config::LegConfig& legs);

  /// A new cycle, its SYNC just sent: no TPDO1 of it in yet, no expectation left.
  void onSync();
  /// After onSync: the judgement of the late answers this cycle may bring. A node that missed
  /// the last cycle may answer that SYNC after this one; its late TPDO1 is then told from this
  /// cycle's by its position: nearer the estimate the law took at the last SYNC (lawRan) or
  /// nearer `prediction_m`, the prediction for this SYNC [m]. Judged only where the two lie more
  /// than 4 r apart, r the largest error of the last cycle's prediction over its measured legs
  /// (at least one count); where they lie closer, or no leg was measured to know r by, the node
  /// is returned (bit n-1: unjudged): its frame is taken as this cycle's, and the law should run
  /// every leg on its estimate, since that frame may be the late answer. Nothing to judge where
  /// the law did not run in the last cycle or `law_runs` (this cycle's law runs on a valid
  /// estimate) is false, or where the late answer came before this SYNC.
  std::uint8_t expectLateAnswers(bool law_runs, const Vec6& prediction_m);
  /// The last cycle's law, for the next cycle's judgement: the lengths it ran on `L_law_m`, the
  /// lengths measured `L_measured_m` against the prediction `L_pred_m`, the nodes whose TPDO1
  /// was missing (bit n-1) [m]. Called only where the law ran on a valid estimate.
  void lawRan(const Vec6& L_law_m, const Vec6& L_measured_m, const Vec6& L_pred_m,
              std::uint8_t missing);
  /// Node `node` (1..6)'s first TPDO1 from now on (until the next SYNC) is taken for its late
  /// answer to the last SYNC where its position lies closer to `late_position` than to
  /// `fresh_position` [increments]: counted in frames (it makes up for the miss) and in
  /// counters().late, not taken as this cycle's, so the cycle waits for the node's next one.
  void expectAfterMiss(int node, double late_position, double fresh_position);

  /// A decoded TPDO1, received at `now_ns`. The same data again within the cycle, or less than
  /// half a period after the last one (a duplicate that crossed the next SYNC: in lockstep the
  /// SYNC follows the last TPDO at once), is a duplicate (harmless). Other data in the cycle
  /// means two producers or a frame from another cycle: a conflict. The newest counts.
  void onTpdo1(const can::Tpdo1& t, std::int64_t now_ns);

  /// Every node's TPDO1 of this cycle is in.
  bool allIn() const;
  /// Node `node`'s last length taken: zero length + position x resolution [m].
  double lengthM(int node) const;
  /// The cycle's close, once per cycle while SYNC runs. One TPDO1 per SYNC: a frame that missed
  /// its deadline arrives later and makes up for one recent miss (kept for missing_tpdo_cycles
  /// + 1 cycles, at most 8); a frame beyond that is a second producer of the node's COB-ID.
  /// Returns those nodes (bit n-1).
  std::uint8_t closeCycle();

  const TpdoNode& node(int n) const { return nodes_[static_cast<std::size_t>(n - 1)]; }
  const TpdoCounters& counters() const { return counters_; }

 private:
  struct Expectation {
    bool judge_first = false;
    double late_position = 0.0;   ///< what the late answer to the last SYNC would carry
    double fresh_position = 0.0;  ///< what the answer to this SYNC would carry
  };
  std::int64_t half_period_ns_;
  double resolution_m_;
  Vec6 zero_length_m_;
  std::array<TpdoNode, 6> nodes_{};
  std::array<Expectation, 6> expect_{};
  TpdoCounters counters_;
  std::array<std::uint32_t, 6> frames_seen_{};  ///< frames at the last closeCycle
  /// Per node, bit k: the cycle k cycles ago had no TPDO1 that a late one has not made up for
  /// since.
  std::array<std::uint8_t, 6> missed_{};
  std::uint8_t missed_window_mask_ = 0;
  // The last cycle's law (lawRan):
  bool law_ran_ = false;
  Vec6 L_law_last_ = Vec6::Zero();  ///< the lengths it ran on: the estimate at its SYNC [m]
  std::uint8_t law_missing_ = 0;    ///< its missing TPDO1s (bit n-1: node n)
  /// Its largest |measured - predicted| over the measured legs [m]; < 0: none measured.
  double law_residual_m_ = -1.0;
};

}  // namespace stewart::controller
