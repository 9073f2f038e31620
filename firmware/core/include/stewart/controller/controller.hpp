// The controller application, portable: the CANopen master of the six drives, the CiA 402
// enable sequence, Computed Torque Control and the supervisor, one cycle at a time. The process
// (firmware/linux, stewart-controller) and the SIL (tools/sil, stewart-sil) drive the same code;
// they differ only in the transport and the clock. Time is passed in, never read; nothing
// allocates after construction.
#pragma once

#include <array>
#include <cstdint>

#include "stewart/can/busload.hpp"
#include "stewart/can/transport.hpp"
#include "stewart/config/config.hpp"
#include "stewart/control/ctc.hpp"
#include "stewart/control/supervisor.hpp"
#include "stewart/controller/tpdo_intake.hpp"
#include "stewart/master/master.hpp"

namespace stewart::controller {

using model::Vec6;

/// Everything the controller needs, derived from the rig file (settingsFor) and flags.
struct Settings {
  master::MasterConfig master;
  control::CtcConfig ctc;
  control::SupervisorConfig supervisor;
  config::LegConfig legs;
  double encoder_resolution_m = 1e-7;  ///< one count of 0x6064 [m]
  double rated_force_N = 500;          ///< 0x6076 [N]
  std::int16_t max_force_per_mille = 3000;
  /// Round each command to per-mille with the last cycle's residual added (error feedback: the
  /// per-mille steps average to the law's force) instead of plainly.
  bool error_feedback_quantiser = true;
  Vec6 home = Vec6::Zero();            ///< the pose the drives are enabled at [m, rad]
  std::int64_t period_ns = 2'000'000;  ///< SYNC period T [ns]
  /// TPDOs are due this long after SYNC (realtime): the worst-case bus time of SYNC + six TPDO1
  /// plus the drive's response allowance (settingsFor, docs/controller.md).
  std::int64_t tpdo_deadline_ns = 1'005'000;
  int enable_timeout_cycles = 500;  ///< all six drives enabled within this many cycles
  int stop_timeout_cycles = 500;    ///< safe stop: all six disabled within this many cycles
  /// A requested stop first slows the reference down to rest along its path over this time,
  /// lets the outer loop settle (4 / sqrt(K_P)), and only then quick stops the drives, which
  /// then ramp from (nearly) rest and close their brakes [s].
  double stop_slowdown_s = 0.1;
  /// The way back after a stop that left legs outside their stroke limits (resetFaults): a
  /// quintic move home whose legs' peak speed is about this [m/s].
  double return_speed_m_per_s = 0.02;
};

/// Lockstep (stewart-controller --clock lockstep, stewart-sil): a cycle's TPDO later than this
/// after its SYNC is missing [ns]. Twice the longest freeze of the TCG test guest seen (996 ms),
/// which stops the plant and the controller alike; a dead plant is still found in
/// missing_tpdo_cycles cycles, this long each.
inline constexpr std::int64_t kLockstepWaitNs = 2'000'000'000;

/// Settings from a loaded rig file: gains from the design values, master objects from the legs
/// and drives, the TPDO deadline from the bus budget. Throws config::ConfigError (no LQR solution).
Settings settingsFor(const config::RigConfig& rig);
/// The start-up check's limits of a trajectory: stroke, leg speed, cond H, the force limit.
control::TrajectoryLimits trajectoryLimitsFor(const config::RigConfig& rig, const Settings& s);
/// The bus-load calculator's input for the rig's bus, rate and heartbeats (start-up check).
can::BusLoadInput busLoadInputFor(const config::RigConfig& rig);

enum class RunState : std::uint8_t {
  kBooting,   ///< NMT reset, boot-up, SDO configuration (the master's phases)
  kEnabling,  ///< SYNC runs; CiA 402 enable sequence, holding forces commanded
  kRunning,   ///< CTC on the trajectory
  kReacting,  ///< the supervisor's safe reaction (quick stop or safe hold), latched
  kStopping,  ///< a requested safe stop: quick stop until every drive is disabled
  kStopped,   ///< done (drives disabled, NMT pre-operational)
  kFailed,    ///< boot or enable failed: error() says why
};
const char* toString(RunState s);

/// One cycle, as the telemetry and the logs see it (a POD: it crosses the telemetry ring).
struct CycleRecord {
  std::int64_t cycle = 0;    ///< SYNC count since NMT start (1 = first SYNC)
  std::int64_t sync_ns = 0;  ///< when SYNC was sent [ns]
  double t_s = -1;           ///< time of this SYNC since the law first took over [s]; < 0 before
  RunState state = RunState::kBooting;
  std::uint8_t sync_counter = 0;
  std::uint8_t tpdo_missing = 0;    ///< bit n-1: node n's TPDO1 not in at the deadline
  std::uint8_t heartbeat_lost = 0;  ///< bit n-1
  std::uint8_t nmt_lost = 0;        ///< bit n-1: node n left operational since NMT start
  /// bit n-1: node n sent more TPDO1s than there were SYNCs, after crediting its misses of the
  /// last missing_tpdo_cycles + 1 cycles (a second producer of its COB-ID; late frames do not)
  std::uint8_t tpdo_conflict = 0;
  std::uint8_t foreign_syncs = 0;  ///< SYNCs of another producer since the last cycle (sat.)
  /// bit n-1: node n's statusword is not operation enabled while the law runs (it was enabled
  /// and the controlword still asks for enable operation: STO, power stage lost)
  std::uint8_t drive_disabled = 0;
  bool bus_down = false;     ///< the interface down (ENETDOWN) or bus-off in this cycle
  bool tx_refused = false;   ///< frames refused by a full TX queue since the last cycle
  std::uint16_t faults = 0;  ///< supervisor fault bits this cycle
  std::uint16_t cause = 0;   ///< the fault that latched the reaction (0: none)
  int fk_iterations = 0;
  bool saturated = false;
  Vec6 L_m = Vec6::Zero();           ///< measured leg lengths [m]
  Vec6 L_ref_m = Vec6::Zero();       ///< reference at the next SYNC [m]
  Vec6 L_pred_m = Vec6::Zero();      ///< predicted lengths at the next SYNC [m]
  Vec6 Ldot_est_m_s = Vec6::Zero();  ///< estimated leg velocities [m/s]
  Vec6 pose = Vec6::Zero();          ///< FK pose [m, rad]
  Vec6 pose_ref = Vec6::Zero();      ///< reference pose at the next SYNC [m, rad]
  Vec6 force_N = Vec6::Zero();       ///< commanded forces as sent (quantised) [N]
  std::array<std::uint16_t, 6> statusword{};
  std::array<std::uint16_t, 6> controlword{};
  std::array<std::int16_t, 6> force_per_mille{};
  std::int64_t tpdo_last_after_sync_ns = -1;  ///< latest TPDO1 arrival after SYNC [ns]
  /// The anomaly counters since the start: duplicate TPDO1, conflicting TPDO1 (TpdoCounters),
  /// foreign SYNC, malformed frames, unexpected NMT states (master::MasterCounters).
  std::array<std::uint64_t, 5> bus_anomalies{};
  // Filled by the process (its clock), not by the core:
  std::int64_t wakeup_latency_ns = 0;  ///< cycle start - deadline [ns]
  std::int64_t compute_ns = 0;         ///< endCycle() execution time [ns]
  std::uint64_t overruns = 0;          ///< grid periods skipped since start
};

class Controller {
 public:
  /// `nominal` and `trajectory` must outlive the controller.
  Controller(const model::Model& nominal, const Settings& settings,
             const control::Trajectory& trajectory, can::Transport& tx);

  void startBoot(std::int64_t now_ns);
  void onFrame(const can::Frame& f, std::int64_t now_ns);
  /// The CAN controller's state from an error frame (the process decodes it): bus-off is a
  /// bus-down fault until a restart reports the bus active again; each change is counted.
  void onBusState(can::BusState s);
  /// A receive met ENETDOWN: the interface went down (a bus-down fault this cycle; sends that
  /// meet it count too).
  void onNetworkDown() { net_down_seen_ = true; }
  /// Changes into warning, error passive and bus-off, and restarts, since the start.
  struct BusStateCounters {
    std::uint64_t warnings = 0, passives = 0, bus_offs = 0, restarts = 0, net_downs = 0;
  };
  const BusStateCounters& busStateCounters() const { return bus_counters_; }
  /// The master's timers (boot, SDO, heartbeats). Call often.
  void poll(std::int64_t now_ns);

  /// True once the drives are started and SYNC should run.
  bool cyclic() const;
  /// Starts a cycle: SYNC. `grid_index`: the clock's period count (trajectory time runs on it).
  void beginCycle(std::int64_t now_ns, std::int64_t grid_index);
  bool inputsComplete() const { return intake_.allIn(); }
  std::int64_t tpdoDeadlineNs() const { return record_.sync_ns + s_.tpdo_deadline_ns; }
  /// Closes the cycle: supervisor, enable sequence or CTC or reaction, RPDOs. No allocation.
  const CycleRecord& endCycle(std::int64_t now_ns);

  /// A safe stop (SIGINT, SIGTERM, end of run): quick stop until every drive is disabled.
  void requestStop();
  /// The explicit fault reset: clears the supervisor's latch and re-enables the drives, holding
  /// the pose measured then. Refused (false, resetRefusal() says why) while a fault is present,
  /// TPDOs are missing, FK fails, or holding that pose needs more than the force limit. Where
  /// the stroke limit is the only fault (a stop that overshot a soft limit, within the drives'
  /// wider 0x607D limits: legs.drive_limit_margin_m), the way back: re-enable and move home at
  /// return_speed_m_per_s (resetNote() says so), the supervisor allowing the legs outside to
  /// move inwards only (Supervisor::resetForReturn).
  bool resetFaults();
  const char* resetRefusal() const { return refusal_; }
  /// What the last accepted reset does, where it is more than holding the pose ("" otherwise).
  const char* resetNote() const { return note_; }

  RunState state() const { return state_; }
  bool finished() const { return state_ == RunState::kStopped || state_ == RunState::kFailed; }
  const char* error() const { return error_; }
  const master::Master& master() const { return master_; }
  const TpdoIntake& tpdoIntake() const { return intake_; }
  const control::Supervisor& supervisor() const { return supervisor_; }
  const Settings& settings() const { return s_; }
  const CycleRecord& last() const { return record_; }
  std::int64_t runStartCycle() const { return run_start_cycle_; }

 private:
  void measure();
  /// What this cycle's measurements tell the supervisor (the law's part filled by running()).
  control::SupervisorInput supervisorInput() const;
  void enabling(std::array<std::uint16_t, 6>& cw, Vec6& f);
  void running(std::array<std::uint16_t, 6>& cw, Vec6& f);
  bool allInState(int state) const;

  const model::Model& model_;
  Settings s_;
  control::HoldTrajectory hold_;
  control::StepTrajectory return_{Vec6::Zero(), Vec6::Zero(), 0.0, 1.0};  ///< the way back
  control::SlowdownTrajectory slowdown_;
  bool slowing_ = false;     ///< in the controlled slowdown of a requested stop
  int slowdown_cycles_ = 0;  ///< its cycles (slowdown and settling) still to go
  const control::Trajectory* active_;
  master::Master master_;
  TpdoIntake intake_;
  control::CtcController ctc_;
  control::Supervisor supervisor_;
  RunState state_ = RunState::kBooting;
  CycleRecord record_;
  std::int64_t grid_index_ = 0, run_start_grid_ = 0, run_start_cycle_ = -1;
  std::int64_t traj_origin_grid_ = 0;  ///< t = 0 of the active trajectory
  int phase_cycles_ = 0;               ///< cycles spent in the current enabling or stopping phase
  Vec6 f_hold_ = Vec6::Zero(), f_last_ = Vec6::Zero(), L_pred_ = Vec6::Zero();
  Vec6 L_ref_sync_ = Vec6::Zero();  ///< the reference at this SYNC (last tick's L_ref_m) [m]
  /// The quantiser's carried rounding error [N] (error feedback while the law runs).
  Vec6 quant_error_N_ = Vec6::Zero();
  bool prediction_valid_ = false, ctc_started_ = false;
  bool prediction_coasted_ = false;  ///< L_pred_ carried over skipped periods (beginCycle)
  /// Nodes that missed the last cycle whose frame in this one could not be judged
  /// (TpdoIntake::expectLateAnswers): the law runs every leg on the estimate in this cycle.
  std::uint8_t unjudged_ = 0;
  /// At the last SYNC the law ran at: the reference, how far the lengths the law took were
  /// from it, and each leg's speed (the larger of the estimate's and the reference's) [m, m/s];
  /// valid from the first such cycle. A fault reset needs each measured length to be where a
  /// stop from there can have taken its leg.
  Vec6 L_ref_last_ = Vec6::Zero(), track_last_ = Vec6::Zero(), v_last_ = Vec6::Zero();
  bool ref_last_valid_ = false;
  std::array<std::uint32_t, 6> emcys_seen_{};
  std::uint64_t foreign_syncs_seen_ = 0;
  std::uint64_t tx_refused_seen_ = 0, tx_net_down_seen_ = 0;
  bool net_down_seen_ = false;
  can::BusState bus_state_ = can::BusState::kActive;
  BusStateCounters bus_counters_;
  std::uint8_t emcy_ = 0;  ///< bit n-1: a new EMCY (not an error reset) from node n this cycle
  char error_[320] = "";
  char refusal_[160] = "";
  char note_[160] = "";
  /// resetFaults' way back from a stop beyond the stroke limits, from the measured pose.
  bool beginReturn(const Vec6& pose);
};

}  // namespace stewart::controller
