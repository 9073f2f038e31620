// The controller's TPDO1 intake on made-up frames: one TPDO1 per node and SYNC taken as the
// cycle's, a duplicate and a conflicting second frame counted, the conflict window (a late frame
// makes up for a miss, one more is a second producer), and the late answer to the last SYNC told
// from this cycle's by its position, with the 4 r rule of when it can be told at all.
#include "stewart/controller/tpdo_intake.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace stewart::controller {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr double kCount = 1e-7;  // one increment [m]
constexpr double kZero = 0.5;    // every leg's length at count 0 [m]

config::LegConfig legs() {
  config::LegConfig l;
  l.zero_length_m = Vec6::Constant(kZero);
  l.min_length_m = Vec6::Constant(0.55);
  l.max_length_m = Vec6::Constant(0.95);
  l.stroke_m = Vec6::Constant(0.5);
  return l;
}

/// A 2 ms cycle, a missing-TPDO tolerance of 3 cycles.
class Intake : public ::testing::Test {
 protected:
  Intake() : in_(2000, 3, kCount, legs()) {}
  /// Node n's TPDO1 at `position` [increments], statusword operation enabled.
  void frame(int n, std::int32_t position, std::int64_t dt_ns = 100'000) {
    now_ += dt_ns;
    in_.onTpdo1(can::Tpdo1{static_cast<std::uint8_t>(n), 0x0637, position}, now_);
  }
  /// A cycle: SYNC, every node but those in `skip` (bit n-1) at 1000 n + 10 k increments (k the
  /// cycle), the close; returns closeCycle's conflict bits.
  std::uint8_t cycle(std::uint8_t skip = 0) {
    sync();
    sendAllBut(skip);
    return in_.closeCycle();
  }
  void sync() {
    now_ = (++k_) * 2 * kMs;
    in_.onSync();
  }
  std::int32_t position(int n) const { return 1000 * n + 10 * static_cast<std::int32_t>(k_); }
  static std::int32_t counts(double L_m) {
    return static_cast<std::int32_t>(std::lround((L_m - kZero) / kCount));
  }
  /// This cycle's frames of every node but those in `skip` (bit n-1).
  void sendAllBut(std::uint8_t skip) {
    for (int n = 1; n <= 6; ++n)
      if (((skip >> (n - 1)) & 1u) == 0) frame(n, position(n));
  }
  /// A cycle with a second frame of node n, other data: closeCycle's conflict bits.
  std::uint8_t cycleWithExtra(int n) {
    sync();
    sendAllBut(0);
    frame(n, position(n) + 1);
    return in_.closeCycle();
  }
  /// The law's record of a cycle that missed `missing`: it ran on L_law, the legs measured off
  /// the prediction by r_m at most (leg 1 by r_m, which must not be missing).
  void lawRan(const Vec6& L_law, double r_m, std::uint8_t missing) {
    Vec6 measured = L_law;
    measured(0) += r_m;
    in_.lawRan(L_law, measured, L_law, missing);
  }
  /// The controller's order in a cycle: SYNC, the judgement, the frames, the close, the law. A
  /// cycle whose frames of `missing` do not come, the law run on L_law with residual r_m.
  void missCycle(std::uint8_t missing, const Vec6& L_law, double r_m) {
    sync();
    in_.expectLateAnswers(true, L_law);
    sendAllBut(missing);
    in_.closeCycle();
    lawRan(L_law, r_m, missing);
  }

  TpdoIntake in_;
  std::int64_t now_ = 0, k_ = 0;
};

TEST_F(Intake, OneFramePerNodeAndSyncIsTheCyclesLength) {
  for (int k = 0; k < 5; ++k) EXPECT_EQ(cycle(), 0);
  EXPECT_TRUE(in_.allIn());
  EXPECT_EQ(in_.node(3).position, position(3));
  EXPECT_DOUBLE_EQ(in_.lengthM(3), kZero + position(3) * kCount);
  EXPECT_EQ(in_.node(3).frames, 5u);
  sync();
  EXPECT_FALSE(in_.allIn()) << "a SYNC starts a cycle with nothing in";
  for (int n = 1; n <= 5; ++n) frame(n, position(n));
  EXPECT_FALSE(in_.allIn()) << "node 6 still missing";
  frame(6, position(6));
  EXPECT_TRUE(in_.allIn());
  EXPECT_EQ(in_.counters().duplicates + in_.counters().conflicts + in_.counters().late, 0u);
}

TEST_F(Intake, ASecondFrameIsADuplicateOrAConflictAndTheNewestCounts) {
  for (int k = 0; k < 5; ++k) cycle();
  sync();
  sendAllBut(0);
  const std::int32_t at = in_.node(2).position;
  EXPECT_EQ(in_.node(2).frames, 6u);
  frame(2, at);
  EXPECT_EQ(in_.counters().duplicates, 1u);
  EXPECT_EQ(in_.node(2).frames, 6u) << "a same-data duplicate is not another frame";
  frame(2, at + 1000);
  EXPECT_EQ(in_.counters().conflicts, 1u);
  EXPECT_EQ(in_.node(2).frames, 7u);
  EXPECT_EQ(in_.node(2).position, at + 1000) << "the newest counts";
  EXPECT_EQ(in_.closeCycle(), 0x02) << "two frames in a cycle without a miss before";
  // A duplicate that crosses the next SYNC (less than half a period after the original, the
  // SYNC in between) is still a duplicate, not another frame; its data stands for the new cycle
  // (a standing leg's answer carries the same).
  in_.onSync();
  frame(2, at + 1000, 0);
  EXPECT_EQ(in_.counters().duplicates, 2u);
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.node(2).frames, 7u);
  // Half a period after the last frame, the same data in a new cycle is that cycle's frame.
  in_.onSync();
  frame(2, at + 1000, 1 * kMs);
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.counters().duplicates, 2u);
  EXPECT_EQ(in_.node(2).frames, 8u);
}

TEST_F(Intake, ALateFrameMakesUpForAMissWithinTheWindowAndOneMoreIsAConflict) {
  for (int k = 0; k < 3; ++k) cycle();
  EXPECT_EQ(cycle(0x08), 0) << "node 4 missed";
  frame(4, position(4) + 1);  // its late answer, before the next SYNC
  EXPECT_EQ(cycle(), 0) << "two frames after none: one per SYNC";
  // A miss is made up for up to missing_tpdo_cycles = 3 cycles later, not 4.
  EXPECT_EQ(cycle(0x08), 0);
  for (int k = 0; k < 2; ++k) EXPECT_EQ(cycle(), 0);
  EXPECT_EQ(cycleWithExtra(4), 0) << "3 cycles on: still in the window";
  EXPECT_EQ(cycle(0x08), 0);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(cycle(), 0);
  EXPECT_EQ(cycleWithExtra(4), 0x08) << "4 cycles on: a second producer";
  EXPECT_EQ(cycleWithExtra(5), 0x10) << "no miss at all: a second producer";
}

TEST_F(Intake, AfterAMissTheFirstFrameNearerTheLastEstimateIsTheLateAnswer) {
  for (int k = 0; k < 3; ++k) cycle();
  const std::int32_t at = in_.node(2).position;
  const std::uint32_t frames = in_.node(2).frames;
  // The last SYNC's estimate at `at`, this SYNC's prediction 3000 counts on.
  sync();
  in_.expectAfterMiss(2, at, at + 3000.0);
  frame(2, at + 1000);
  EXPECT_FALSE(in_.node(2).in) << "the late answer does not complete this cycle";
  EXPECT_EQ(in_.node(2).position, at) << "nor is it this cycle's position";
  EXPECT_EQ(in_.node(2).frames, frames + 1) << "it makes up for the miss";
  EXPECT_EQ(in_.counters().late, 1u);
  // Only the first frame is judged: the next one is this cycle's, wherever it lies.
  frame(2, at + 1200);
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.node(2).position, at + 1200);
  EXPECT_EQ(in_.counters().late, 1u);
  EXPECT_EQ(in_.counters().conflicts, 0u);
  // Nearer this SYNC's prediction (past the midpoint): this cycle's answer.
  sync();
  in_.expectAfterMiss(2, at, at + 3000.0);
  frame(2, at + 1600);
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.counters().late, 1u);
  // The next SYNC clears an expectation nobody used.
  sync();
  in_.expectAfterMiss(2, at, at + 3000.0);
  sync();
  frame(2, at);
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.counters().late, 1u);
}

TEST_F(Intake, TheLateAnswerIsJudgedOnlyWhereEstimateAndPredictionLieMoreThanFourRApart) {
  for (int k = 0; k < 3; ++k) cycle();
  const Vec6 L_last = Vec6::Constant(0.6);
  const double r = 50 * kCount;
  // Node 2 misses; the law runs on L_last, r = 50 counts over the legs measured.
  missCycle(0x02, L_last, r);
  // The next SYNC's prediction 300 counts on: beyond 4 r = 200 counts, so it is judged.
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, L_last + Vec6::Constant(300 * kCount)), 0)
      << "judged: no node left to the estimate";
  frame(2, counts(0.6) + 20);
  EXPECT_EQ(in_.counters().late, 1u) << "20 counts from the last estimate: the late answer";
  EXPECT_FALSE(in_.node(2).in);
  frame(2, counts(0.6) + 290);
  EXPECT_TRUE(in_.node(2).in) << "the next one is this cycle's";
  sendAllBut(0x02);
  EXPECT_EQ(in_.closeCycle(), 0) << "the late answer made up for the miss";
  in_.lawRan(L_last, L_last, L_last, 0);

  // Node 2 misses again; the next prediction only 150 counts from the estimate: not judged,
  // the node is returned and its frame taken as this cycle's.
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, L_last), 0) << "nobody missed the last cycle";
  sendAllBut(0x02);
  in_.closeCycle();
  lawRan(L_last, r, 0x02);
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, L_last + Vec6::Constant(150 * kCount)), 0x02);
  frame(2, counts(0.6));
  EXPECT_TRUE(in_.node(2).in);
  EXPECT_EQ(in_.counters().late, 1u);
}

TEST_F(Intake, NothingIsJudgedWithoutBothLawsOrWhereTheLateAnswerCameBeforeTheSync) {
  for (int k = 0; k < 3; ++k) cycle();
  const Vec6 L_last = Vec6::Constant(0.6);
  const Vec6 far = L_last + Vec6::Constant(1000 * kCount);
  // This cycle's law does not run on a valid estimate.
  missCycle(0x04, L_last, 10 * kCount);
  sync();
  EXPECT_EQ(in_.expectLateAnswers(false, far), 0);
  frame(3, counts(0.6));
  EXPECT_TRUE(in_.node(3).in) << "no expectation was set";
  sendAllBut(0x04);
  in_.closeCycle();
  // The last cycle's law did not run.
  sync();
  in_.expectLateAnswers(true, far);
  sendAllBut(0x04);
  in_.closeCycle();
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, far), 0);
  frame(3, counts(0.6));
  EXPECT_TRUE(in_.node(3).in);
  sendAllBut(0x04);
  in_.closeCycle();
  // All six missing: no measured leg to know r by, so every node is returned unjudged.
  sync();
  in_.expectLateAnswers(true, far);
  in_.closeCycle();
  in_.lawRan(L_last, L_last, L_last, 0x3F);
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, far), 0x3F);
  sendAllBut(0);
  in_.closeCycle();
  in_.lawRan(L_last, L_last, L_last, 0);
  // The late answer came before this SYNC: it made up for the miss; nothing left to judge.
  missCycle(0x04, L_last, 10 * kCount);
  frame(3, counts(0.6));
  sync();
  EXPECT_EQ(in_.expectLateAnswers(true, far), 0);
  frame(3, counts(0.6) + 1000);
  EXPECT_TRUE(in_.node(3).in);
  EXPECT_EQ(in_.counters().late, 0u);
}

}  // namespace
}  // namespace stewart::controller
