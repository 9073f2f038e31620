// The controller's supervisor, portable: each cycle it is told what the master and the control
// law saw (missing TPDOs, positions, the one-cycle prediction, FK, heartbeats, EMCY, limits) and
// decides whether the rig must go to its safe reaction, once a fault has lasted the configured
// number of consecutive cycles. Latched until an explicit reset; the last N cycles are kept in
// a preallocated fault record. No allocation after construction.
#pragma once

#include <cstdint>
#include <vector>

#include "stewart/model/types.hpp"

namespace stewart::control {

using model::Vec6;

/// Fault kinds (bit flags).
namespace fault {
inline constexpr std::uint16_t kMissingTpdo = 1 << 0;  ///< a drive's TPDO1 not in by the deadline
inline constexpr std::uint16_t kImplausiblePosition = 1
                                                      << 1;  ///< far from the one-cycle prediction
inline constexpr std::uint16_t kStalePosition = 1 << 2;      ///< unchanged while predicted to move
inline constexpr std::uint16_t kFkFailed = 1 << 3;       ///< forward kinematics did not converge
inline constexpr std::uint16_t kHeartbeatLost = 1 << 4;  ///< a drive's heartbeat stopped
inline constexpr std::uint16_t kEmcy = 1 << 5;           ///< a drive sent an EMCY (not a reset)
inline constexpr std::uint16_t kStrokeLimit = 1 << 6;    ///< a leg outside [min, max] length
inline constexpr std::uint16_t kForceLimit = 1 << 7;     ///< a command at the force limit
/// A started drive sent a boot-up or left operational: it lost its configuration (a reset, a
/// foreign NMT command) and must be booted again; no fault reset brings it back.
inline constexpr std::uint16_t kDriveNmt = 1 << 8;
inline constexpr std::uint16_t kForeignSync = 1 << 9;  ///< a second SYNC producer on the bus
/// A second TPDO1 of a node with other data in the same cycle (two producers of one COB-ID)
inline constexpr std::uint16_t kConflictingTpdo = 1 << 10;
/// A drive's statusword left operation enabled while the master commanded enable operation:
/// its power stage went off on its own (STO, power stage lost), without a fault and an EMCY.
inline constexpr std::uint16_t kDriveDisabled = 1 << 11;
/// The controller's CAN interface is down (ENETDOWN on a send or receive) or its controller
/// reported bus-off: nothing it sends reaches the drives until the bus is back.
inline constexpr std::uint16_t kBusDown = 1 << 12;
/// Frames of this cycle (SYNC, RPDOs) were refused by a full transmit queue (ENOBUFS).
inline constexpr std::uint16_t kTxRefused = 1 << 13;
inline constexpr int kKinds = 14;
}  // namespace fault
const char* faultName(std::uint16_t single_fault_bit);
/// The index of a fault kind in SupervisorConfig::cycles: its bit number.
constexpr int kindIndex(std::uint16_t single_fault_bit) {
  int k = 0;
  while (k < fault::kKinds && single_fault_bit != (1u << k)) ++k;
  return k;
}

enum class Reaction : std::uint8_t {
  kQuickStop,  ///< every drive to quick stop (controlword 0x0002)
  kSafeHold,   ///< keep the drives enabled and hold the last good pose
};

struct SupervisorConfig {
  /// Consecutive faulty cycles after which each kind leads to the reaction (index = bit number).
  int cycles[fault::kKinds] = {2, 2, 10, 1, 1, 1, 1, 25, 1, 1, 2, 1, 1, 2};
  double max_prediction_error_m = 1e-3;  ///< |L - L_predicted| beyond this is implausible
  /// Predicted motion per cycle that a frozen count contradicts [m].
  double stale_motion_m = 1e-6;
  /// Reference motion per cycle that a frozen count contradicts [m]: a healthy leg's count
  /// changes by the reference's change plus its tracking error's.
  double stale_reference_motion_m = 1e-6;
  Reaction reaction = Reaction::kQuickStop;
  int record_cycles = 500;  ///< length of the fault record
};

struct SupervisorInput {
  std::uint8_t tpdo_missing = 0;    ///< bit n-1: node n's TPDO1 missing this cycle
  std::uint8_t heartbeat_lost = 0;  ///< bit n-1
  std::uint8_t emcy = 0;            ///< bit n-1: node n sent an EMCY (error code != 0) this cycle
  std::uint8_t nmt_lost = 0;        ///< bit n-1: node n left operational since NMT start
  std::uint8_t tpdo_conflict = 0;   ///< bit n-1: two different TPDO1 of node n since last cycle
  bool foreign_sync = false;        ///< a SYNC this master did not send came this cycle
  std::uint8_t drive_disabled = 0;  ///< bit n-1: node n not in operation enabled, commanded so
  bool bus_down = false;            ///< the interface down or bus-off this cycle
  bool tx_refused = false;          ///< a frame of this cycle refused (ENOBUFS)
  bool fk_ok = true;
  bool force_saturated = false;       ///< the law hit the force limit this cycle
  Vec6 L_m = Vec6::Zero();            ///< measured leg lengths [m]
  Vec6 L_predicted_m = Vec6::Zero();  ///< last cycle's prediction for this SYNC [m]
  bool prediction_valid = false;      ///< false on the first cycle
  /// The reference's leg lengths at this SYNC [m] (valid with the prediction): the stale check's
  /// second witness of motion, which no estimate of the measurements can talk away.
  Vec6 L_reference_m = Vec6::Zero();
};

struct SupervisorVerdict {
  bool react = false;          ///< the safe reaction is (still) required
  bool triggered_now = false;  ///< this cycle latched it
  std::uint16_t faults = 0;    ///< kinds present this cycle
  std::uint16_t cause = 0;     ///< the kind that latched the reaction
  std::int64_t latched_cycle = -1;
};

/// What one cycle's measurement says before the law uses it: the tests step() makes of the
/// lengths, leg by leg (bit i-1: leg i), from the same input.
struct MeasurementDoubt {
  /// |L - L_predicted| > max_prediction_error_m: a length the law must not act on.
  std::uint8_t implausible = 0;
  /// The count stood still since the last SYNC while the reference moved by more than
  /// stale_reference_motion_m: the leg runs on its prediction. The reference alone decides, not the
  /// prediction: a controller that runs such a leg on its prediction must not be able to keep
  /// itself in that state.
  std::uint8_t frozen_under_reference = 0;
  bool any() const { return (implausible | frozen_under_reference) != 0; }
};

struct FaultRecordEntry {
  std::int64_t cycle = 0;
  std::uint16_t faults = 0;
  Vec6 L_m = Vec6::Zero();
  Vec6 L_predicted_m = Vec6::Zero();
};

class Supervisor {
 public:
  Supervisor(const SupervisorConfig& config, const Vec6& min_length_m, const Vec6& max_length_m);

  /// One cycle; `cycle` is the SYNC count.
  SupervisorVerdict step(std::int64_t cycle, const SupervisorInput& in);
  /// The length tests of step() on `in` (L_m, L_predicted_m, prediction_valid, L_reference_m,
  /// tpdo_missing) without changing any state: what the controller needs before its law runs.
  MeasurementDoubt doubt(const SupervisorInput& in) const;
  /// The explicit fault reset: clears the latch and the counters (the drives need their own
  /// fault reset too); returns false while a fault is still present in the last cycle.
  bool reset();
  /// The fault reset after a stop that left legs outside [min, max] (the stroke limit the only
  /// fault of the last cycle): clears the latch like reset(), and from then on, for up to
  /// `cycles` cycles or until every leg is inside again, a leg outside is a stroke-limit fault
  /// only where it is more than `tolerance_m` further out than the furthest-in length it has had
  /// since (`L_m` now). So the way back is allowed, going further out is not. Returns false
  /// where another fault is present.
  bool resetForReturn(const Vec6& L_m, double tolerance_m, int cycles);
  /// Cycles of the way back still allowed (resetForReturn); 0 outside it.
  int returnCycles() const { return return_cycles_; }
  bool latched() const { return verdict_.react; }
  const SupervisorVerdict& verdict() const { return verdict_; }
  /// doubt()'s frozen_under_reference of the last step.
  std::uint8_t frozenUnderReference() const { return frozen_under_reference_; }
  /// The last record_cycles cycles, oldest first (copied into `out`, which must hold them).
  std::size_t record(FaultRecordEntry* out, std::size_t capacity) const;
  const SupervisorConfig& config() const { return cfg_; }

 private:
  SupervisorConfig cfg_;
  Vec6 min_, max_;
  int count_[fault::kKinds] = {};
  Vec6 last_L_ = Vec6::Zero();
  bool have_last_ = false;
  int stale_count_[6] = {};
  Vec6 last_ref_ = Vec6::Zero();  ///< the reference at the last SYNC with a prediction [m]
  bool have_last_ref_ = false;
  std::uint8_t frozen_under_reference_ = 0;
  std::uint16_t last_faults_ = 0;
  int return_cycles_ = 0;  ///< resetForReturn: cycles of the way back left
  double return_tolerance_m_ = 0;
  Vec6 return_min_ = Vec6::Zero(), return_max_ = Vec6::Zero();  ///< the bounds meanwhile [m]
  SupervisorVerdict verdict_;
  std::vector<FaultRecordEntry> ring_;  ///< sized once in the constructor
  std::size_t head_ = 0, size_ = 0;
};

}  // namespace stewart::control
