// The supervisor reacts to each fault kind exactly when it has lasted its configured number of
// consecutive cycles, not one cycle before; intermittent faults do not add up; the latch holds
// until an explicit reset, which is refused while the fault is present; stale and implausible
// positions are told from a platform at rest; the fault record keeps the last cycles in order.
#include "stewart/control/supervisor.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace stewart::control {
namespace {

const Vec6 kMin = Vec6::Constant(0.36), kMax = Vec6::Constant(0.84);
const Vec6 kL = (Vec6() << 0.6124, 0.4659, 0.4207, 0.7662, 0.5371, 0.4940).finished();

SupervisorInput good() {
  SupervisorInput in;
  in.L_m = kL;
  in.L_predicted_m = kL;
  in.prediction_valid = true;
  return in;
}

/// Makes `in` faulty in the way of fault bit k.
void inject(int k, SupervisorInput& in) {
  switch (1 << k) {
    case fault::kMissingTpdo: in.tpdo_missing = 0x04; break;
    case fault::kImplausiblePosition:
      in.L_m(2) += 5e-3;
      in.L_predicted_m = in.L_m;
      in.L_predicted_m(2) -= 5e-3;
      break;
    case fault::kFkFailed: in.fk_ok = false; break;
    case fault::kHeartbeatLost: in.heartbeat_lost = 0x20; break;
    case fault::kEmcy: in.emcy = 0x01; break;
    case fault::kStrokeLimit:
      in.L_m(0) = 0.85;
      in.L_predicted_m(0) = 0.85;
      break;
    case fault::kForceLimit: in.force_saturated = true; break;
    case fault::kDriveNmt: in.nmt_lost = 0x04; break;
    case fault::kForeignSync: in.foreign_sync = true; break;
    case fault::kConflictingTpdo: in.tpdo_conflict = 0x02; break;
    case fault::kDriveDisabled: in.drive_disabled = 0x08; break;
    case fault::kBusDown: in.bus_down = true; break;
    case fault::kTxRefused: in.tx_refused = true; break;
    default: break;
  }
}

class EveryKind : public ::testing::TestWithParam<int> {};

TEST_P(EveryKind, ReactsAtItsCycleCountAndNotBefore) {
  const int k = GetParam();
  SupervisorConfig cfg;
  Supervisor s(cfg, kMin, kMax);
  for (int c = 0; c < 5; ++c) EXPECT_FALSE(s.step(c, good()).react);
  const int n = cfg.cycles[k];
  for (int c = 1; c <= n; ++c) {
    SupervisorInput in = good();
    inject(k, in);
    const SupervisorVerdict v = s.step(100 + c, in);
    EXPECT_EQ(v.faults & (1 << k), 1 << k) << faultName(static_cast<std::uint16_t>(1 << k));
    EXPECT_EQ(v.react, c == n) << faultName(static_cast<std::uint16_t>(1 << k)) << " cycle " << c;
    if (c == n) {
      EXPECT_TRUE(v.triggered_now);
      EXPECT_EQ(v.cause, 1 << k);
      EXPECT_EQ(v.latched_cycle, 100 + n);
    }
  }
}

// Every kind but the stale position (bit 2), which needs predicted motion: its own test below.
INSTANTIATE_TEST_SUITE_P(Supervisor, EveryKind,
                         ::testing::Values(0, 1, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13));

TEST(Supervisor, IntermittentFaultsDoNotAddUp) {
  SupervisorConfig cfg;
  cfg.cycles[0] = 3;  // missing TPDO
  Supervisor s(cfg, kMin, kMax);
  SupervisorInput bad = good();
  bad.tpdo_missing = 1;
  for (int c = 0; c < 30; ++c) EXPECT_FALSE(s.step(c, c % 3 == 2 ? good() : bad).react) << c;
  s.step(30, bad);
  s.step(31, bad);
  EXPECT_TRUE(s.step(32, bad).react);
}

TEST(Supervisor, LatchedUntilAnExplicitResetWhichWaitsForTheFaultToGo) {
  Supervisor s(SupervisorConfig{}, kMin, kMax);
  SupervisorInput bad = good();
  bad.emcy = 2;
  EXPECT_TRUE(s.step(0, bad).react);
  EXPECT_TRUE(s.step(1, good()).react) << "latched";
  EXPECT_FALSE(s.step(2, good()).triggered_now);
  SupervisorInput still = good();
  still.heartbeat_lost = 1;
  s.step(3, still);
  EXPECT_FALSE(s.reset()) << "a fault is present";
  EXPECT_TRUE(s.latched());
  s.step(4, good());
  EXPECT_TRUE(s.reset());
  EXPECT_FALSE(s.latched());
  EXPECT_FALSE(s.step(5, good()).react);
}

// The way back after a stop that left leg 3 below its stroke limit (0.36 m): resetForReturn
// takes the stroke limit as the only fault, and while the way back lasts the leg may move in,
// not out by more than the tolerance from the furthest-in length it has had; the other legs keep
// their limits; once every leg is inside (or the cycles are up) the limits are the limits.
TEST(Supervisor, TheWayBackAllowsALegOutsideToMoveInwardsOnly) {
  constexpr double kTol = 1e-3;
  auto at = [](double L3) {
    SupervisorInput in = good();
    in.L_m(2) = L3;
    in.prediction_valid = false;  // as in the reacting state
    return in;
  };
  Supervisor s(SupervisorConfig{}, kMin, kMax);
  EXPECT_TRUE(s.step(0, at(0.357)).react);
  SupervisorInput also = at(0.357);
  also.emcy = 1;
  s.step(1, also);
  EXPECT_FALSE(s.resetForReturn(at(0.357).L_m, kTol, 100)) << "another fault present";
  EXPECT_FALSE(s.reset()) << "the stroke limit is present";
  s.step(2, at(0.357));
  ASSERT_TRUE(s.resetForReturn(at(0.357).L_m, kTol, 100));
  EXPECT_FALSE(s.latched());
  EXPECT_EQ(s.step(3, at(0.3565)).faults, 0) << "within the tolerance outwards";
  EXPECT_EQ(s.step(4, at(0.358)).faults, 0) << "inwards";
  EXPECT_EQ(s.step(5, at(0.3595)).faults, 0);
  EXPECT_EQ(s.step(6, at(0.3586)).faults, 0) << "0.9 mm back out from 0.3595";
  EXPECT_EQ(s.step(7, at(0.3584)).faults, fault::kStrokeLimit) << "1.1 mm back out";
  EXPECT_TRUE(s.latched());

  // Another leg going out during the way back is a fault at once.
  Supervisor t(SupervisorConfig{}, kMin, kMax);
  t.step(0, at(0.357));
  ASSERT_TRUE(t.resetForReturn(at(0.357).L_m, kTol, 100));
  SupervisorInput other = at(0.357);
  other.L_m(0) = 0.8405;
  EXPECT_EQ(t.step(1, other).faults, fault::kStrokeLimit);

  // Back inside: leg 3 has its limit again.
  Supervisor u(SupervisorConfig{}, kMin, kMax);
  u.step(0, at(0.357));
  ASSERT_TRUE(u.resetForReturn(at(0.357).L_m, kTol, 100));
  EXPECT_EQ(u.step(1, at(0.3601)).faults, 0);
  EXPECT_EQ(u.returnCycles(), 0);
  EXPECT_EQ(u.step(2, at(0.3599)).faults, fault::kStrokeLimit);

  // The cycles are up with the leg still outside: a fault.
  Supervisor v(SupervisorConfig{}, kMin, kMax);
  v.step(0, at(0.357));
  ASSERT_TRUE(v.resetForReturn(at(0.357).L_m, kTol, 3));
  EXPECT_EQ(v.step(1, at(0.357)).faults, 0);
  EXPECT_EQ(v.step(2, at(0.357)).faults, 0);
  EXPECT_EQ(v.step(3, at(0.357)).faults, 0);
  EXPECT_EQ(v.step(4, at(0.357)).faults, fault::kStrokeLimit);
}

TEST(Supervisor, StalePositionNeedsPredictedMotionARestingPlatformIsFine) {
  SupervisorConfig cfg;
  Supervisor s(cfg, kMin, kMax);
  for (int c = 0; c < 50; ++c) EXPECT_FALSE(s.step(c, good()).react) << "at rest, counts constant";
  // Frozen encoder on leg 4 while the prediction says the leg moves 10 um per cycle.
  for (int c = 1; c <= cfg.cycles[2]; ++c) {
    SupervisorInput in = good();
    in.L_predicted_m(3) = kL(3) + 1e-5;
    const SupervisorVerdict v = s.step(100 + c, in);
    EXPECT_EQ(v.react, c == cfg.cycles[2]) << c;
    // Stale by the prediction alone: the controller keeps the count (a prediction it made from
    // its own prediction must not keep a leg off its measurement).
    EXPECT_EQ(s.frozenUnderReference(), 0) << c;
  }
  EXPECT_EQ(s.verdict().cause, fault::kStalePosition);
}

TEST(Supervisor, StalePositionAlsoWhenOnlyTheReferenceMoves) {
  // The disturbance observer's case: the prediction has taken the frozen count up and stands
  // still, the reference goes on. A reference step of more than stale_reference_motion_m per
  // cycle under a frozen count is stale; one of less is not (the tracking error may take it up).
  for (const double step_m : {2e-6, 8e-6}) {
    SupervisorConfig cfg;
    cfg.stale_motion_m = 3e-5;  // the prediction's witness is not what moves here
    cfg.stale_reference_motion_m = 5e-6;
    Supervisor s(cfg, kMin, kMax);
    bool reacted = false;
    for (int c = 0; c <= cfg.cycles[2]; ++c) {
      SupervisorInput in = good();
      in.L_reference_m = kL;
      in.L_reference_m(1) += step_m * c;
      // Asked before the step (as the controller does before its law), doubt() says what the
      // step then records, and changes nothing.
      const MeasurementDoubt before = s.doubt(in);
      EXPECT_EQ(s.doubt(in).frozen_under_reference, before.frozen_under_reference);
      reacted = s.step(c, in).react;
      // The legs the controller runs on its prediction: frozen while the reference moves.
      const int expected = c > 0 && step_m > cfg.stale_reference_motion_m ? 0b10 : 0;
      EXPECT_EQ(before.frozen_under_reference, expected) << c;
      EXPECT_EQ(s.frozenUnderReference(), expected) << c;
      EXPECT_EQ(before.implausible, 0) << c;
      if (step_m > cfg.stale_reference_motion_m) {
        EXPECT_EQ(reacted, c == cfg.cycles[2]) << c;
      }
    }
    EXPECT_EQ(reacted, step_m > cfg.stale_reference_motion_m) << step_m;
  }
}

TEST(Supervisor, DoubtNamesTheImplausibleLegBeforeTheStepCountsIt) {
  SupervisorConfig cfg;
  Supervisor s(cfg, kMin, kMax);
  s.step(0, good());
  SupervisorInput in = good();
  in.L_m(4) += 1.5 * cfg.max_prediction_error_m;  // leg 5 jumps
  const MeasurementDoubt d = s.doubt(in);
  EXPECT_EQ(d.implausible, 0b10000);
  EXPECT_TRUE(d.any());
  EXPECT_EQ(s.step(1, in).faults, fault::kImplausiblePosition);
  in.tpdo_missing = 0b1;  // a cycle without all six lengths tests none of them
  EXPECT_FALSE(s.doubt(in).any());
  SupervisorInput first = good();
  first.prediction_valid = false;  // nor one without a prediction
  first.L_m(4) += 1.0;
  EXPECT_FALSE(s.doubt(first).any());
}

TEST(Supervisor, FaultRecordKeepsTheLastCyclesInOrder) {
  SupervisorConfig cfg;
  cfg.record_cycles = 4;
  Supervisor s(cfg, kMin, kMax);
  for (int c = 0; c < 10; ++c) {
    SupervisorInput in = good();
    if (c == 8) in.fk_ok = false;
    s.step(c, in);
  }
  std::vector<FaultRecordEntry> rec(8);
  ASSERT_EQ(s.record(rec.data(), rec.size()), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(rec[static_cast<std::size_t>(i)].cycle, 6 + i);
  EXPECT_EQ(rec[2].faults, fault::kFkFailed);
  EXPECT_EQ(rec[3].faults, 0);
}

}  // namespace
}  // namespace stewart::control
