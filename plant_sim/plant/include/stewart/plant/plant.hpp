// The plant: the platform's true dynamics (RK4, fixed substeps), six emulated drives on one
// transport, their actuators (per-mille target, force limit, first-order lag), encoders
// (quantised to the resolution), the drives' quick stop on their 0x6085 ramp, the holding brakes,
// the mechanical end stops and a scenario of disturbances and faults. Time is passed in
// (CLOCK_MONOTONIC ns); the process (src/main.cpp) owns the clock.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "stewart/can/transport.hpp"
#include "stewart/config/config.hpp"
#include "stewart/drive/drive.hpp"
#include "stewart/model/integrator.hpp"

namespace stewart::plant {

using model::Vec6;

/// A leg's holding brake: open, holding (the leg length locked), or slipping (a load above the
/// holding force, or closed on a moving leg: friction that stops the leg with up to the holding
/// force, and holds once it stands still).
enum class BrakeState : std::uint8_t { kOpen = 0, kHolding = 1, kSlipping = 2 };

/// The plant's true state, once per SYNC (published on LCM as plant_truth_t).
struct Truth {
  double t_s = 0;  ///< plant time since release [s]
  /// The arrival on the bus of the last SYNC the plant answered (its time base, CLOCK_MONOTONIC
  /// where the frames came from SocketCAN) [ns]; 0 before the first
  std::int64_t sync_arrival_ns = 0;
  Vec6 pose = Vec6::Zero(), twist = Vec6::Zero();
  Vec6 L = Vec6::Zero(), Ldot = Vec6::Zero();  ///< [m], [m/s]
  Vec6 force_N = Vec6::Zero();                 ///< applied by the actuators (no end stops) [N]
  double kinetic_J = 0, potential_J = 0;
  std::array<drive::State, 6> drive_state{};
  std::array<BrakeState, 6> brake{};
  Vec6 brake_force_N = Vec6::Zero();  ///< force the brakes apply to the legs [N]
  /// Realtime: how far the physics trailed the SYNC's arrival when the encoders latched (it
  /// could not catch up within one pass, Plant::passSubsteps) [s]; 0 in lockstep
  double lag_s = 0;
  double slipped_s = 0;  ///< realtime: wall time the physics has dropped so far (PlantStats) [s]
};

struct PlantStats {
  std::uint64_t syncs = 0, substeps = 0, events_applied = 0;
  std::uint64_t cycle_mismatch = 0;  ///< SYNCs at which the drives' 0x1006 differed
  std::uint64_t brake_closings = 0, brake_slips = 0;  ///< brakes that began holding / slipping
  std::uint64_t stop_saturations = 0;        ///< substeps a leg on its ramp was at its force limit
  double stop_excursion_max_m = 0;           ///< largest |L - L at the stop's start| in a stop [m]
  double brake_slip_max_m = 0;               ///< the longest slip of one brake while closed [m]
  double brake_hold_drift_max_m = 0;         ///< largest |L - lock| of a holding brake [m]
  double brake_close_speed_max_m_per_s = 0;  ///< largest |Ldot| as a brake closed [m/s]
  double realtime_lag_max_s = 0;             ///< largest wall-time lead over the physics (realtime)
  std::uint64_t timers_caught_up = 0;        ///< drive timers a late poll ran at their own time
  /// Realtime: from a SYNC's arrival on the bus (its kernel receive time) to when this process
  /// read it; the encoders latch at the arrival all the same (Plant::onFrame) [s]
  double sync_read_delay_max_s = 0, sync_read_delay_sum_s = 0;
  /// Realtime, when the physics costs more than wall time: calls of poll() and SYNCs whose
  /// catch-up ran out of its substeps (Plant::passSubsteps) with the physics still behind
  std::uint64_t passes_behind = 0, syncs_sampled_behind = 0;
  double sync_sample_lag_max_s = 0;  ///< the largest Truth::lag_s [s]
  /// Slips: the physics fell a further maxLagS() behind while it integrated without pause, so
  /// it dropped its lag (runs slower than wall time from there), and the drives sent EMCY
  /// kPhysicsOverrun once per episode
  std::uint64_t realtime_slips = 0, overrun_episodes = 0;
  double realtime_slipped_s = 0;  ///< wall time dropped by the slips [s]
};

class Plant {
 public:
  /// `lockstep`: exactly one period 0x1006 of physics per SYNC; else physics follows the time
  /// passed to poll(). Throws std::invalid_argument for a scenario that names a missing node.
  Plant(const config::RigConfig& rig, const config::Scenario& scenario, bool lockstep,
        can::Transport& tx);

  void powerOn(std::int64_t now_ns);
  /// Every frame from the bus; SYNC runs the cycle (advance, sample, TPDOs, apply RPDOs).
  /// `arrival_ns` (<= now_ns) is when the frame was on the bus (the kernel's receive time):
  /// in realtime the encoders latch a SYNC's sample then, as a drive's do, however much later
  /// this process got to read it; everything else happens at `now_ns`.
  void onFrame(const can::Frame& f, std::int64_t now_ns, std::int64_t arrival_ns);
  void onFrame(const can::Frame& f, std::int64_t now_ns) { onFrame(f, now_ns, now_ns); }
  /// Timers of the drives; in realtime also the physics up to `now_ns`, each timer that expired
  /// before it at its own time.
  void poll(std::int64_t now_ns);
  std::int64_t nextDeadline() const;
  /// Lockstep only: `dt_s` of physics pass without a SYNC, each drive keeping the target it
  /// applies (a controller that stalled between two SYNCs while the platform moved on; the SIL's
  /// SilRig::stall). Before release nothing moves.
  void coast(double dt_s);

  bool released() const { return released_; }
  /// True once after each SYNC (for publishing the truth).
  bool takeCycle() {
    const bool c = cycle_;
    cycle_ = false;
    return c;
  }
  Truth truth();
  const drive::Drive& drive(int node) const { return drives_[static_cast<std::size_t>(node - 1)]; }
  drive::Drive& drive(int node) { return drives_[static_cast<std::size_t>(node - 1)]; }
  const PlantStats& stats() const { return stats_; }
  const model::State& state() const { return x_; }
  double time() const { return t_s_; }

  /// Realtime: the most RK4 substeps one call of poll() or one SYNC integrates: one period
  /// 0x1006 of smooth motion (ceil(0x1006 / plant.substep_s)) plus one per leg for a ramp's
  /// end. A plant that cannot keep up falls behind instead of keeping the drives off the bus.
  int passSubsteps() const;
  /// Realtime: how much further the physics may fall behind while it integrates without pause
  /// before it slips: the drives' SYNC watchdog time (plant.sync_timeout_periods x 0x1006, one
  /// period when the watchdog is off) [s].
  double maxLagS() const;

  /// Encoder count of a leg length: round((L - zero) / resolution), saturated to i32.
  static std::int32_t encoderCount(double L_m, double zero_m, double resolution_m);

 private:
  void onSync(std::uint8_t counter, std::int64_t now_ns, std::int64_t arrival_ns);
  /// The next substep's length: plant.substep_s for smooth motion, plant.contact_substep_s while
  /// a non-smooth force acts or can start within one substep (stop ramps, brakes, end stops,
  /// rest pads).
  double stepSize() const;
  /// Integrates exactly to plant time t_end_s in equal substeps of at most stepSize().
  void advanceTo(double t_end_s);
  void substep(double h_s);
  void applyEvents(double t_s, std::int64_t now_ns);
  /// Takes the drives' commands; a leg entering a stop starts its ramp from its present state.
  void takeCommands();
  /// True while leg i follows its drive's quick stop ramp (a stop, the brake not yet closed).
  bool followsRamp(std::size_t i) const;
  /// Realtime: whole substeps up to `now_ns`, each ending at a ramp's end inside it, at most
  /// `budget` of them (decremented); true if the physics got there.
  bool integrateTo(std::int64_t now_ns, int& budget);
  /// Realtime, after a poll(): judges the lag left (behind, slip, overrun EMCY).
  void judgeLag(std::int64_t now_ns, bool behind);
  /// The communication period the realtime limits scale with [s].
  double periodS() const;
  /// poll() of a released realtime plant; true if its physics reached `now_ns`.
  bool pollRealtime(std::int64_t now_ns);
  /// The drive's standstill: one encoder count per communication period [m/s].
  double standstillSpeed(std::size_t i) const;
  /// Leg i's actuator force within the substep outside the ramp: its target through the
  /// first-order lag (exact: f(t) = target + (f0 - target) exp(-(t - t0) / tau), `lag_decay` the
  /// exponential at that time), none, or on a closed brake what it held when the brake closed [N].
  double actuatorForce(int i, double lag_decay) const;
  /// Actuators (outside the ramps) and end stops at plant time t_s [N].
  Vec6 legForces(const model::DynamicsData& d, double t_s) const;
  /// The forces of the constrained legs given the other leg forces `f` and the wrench `w` [N]:
  /// legs on their quick stop ramp follow it up to the drive's force limit, holding brakes keep
  /// their leg length and slipping ones stop their leg, up to the holding force (solved
  /// together in joint space). `saturated` gets the legs that needed more than their limit. A
  /// ramp decelerates where it has not ended by `ramp_from_s`: the substep's start within a
  /// substep (no ramp ends inside one, advanceTo), the time itself after it.
  Vec6 constraintForces(const model::DynamicsData& d, double t_s, double ramp_from_s, const Vec6& f,
                        const Vec6& w, std::array<bool, 6>* saturated) const;
  /// The earliest end of a quick stop ramp still running after t_s_ [s] (infinity if none).
  double nextRampEnd() const;
  /// Opens and closes the brakes by the drives' states and the data-sheet delays (substep start).
  void switchBrakes();
  /// After a substep: the actuators' forces on their ramps; holding brakes that ran out of force
  /// slip; slipping ones that stopped within their force at the standstill hold again.
  void afterSubstep();
  Vec6 padWrench(const model::DynamicsData& d) const;

  config::RigConfig rig_;
  config::Scenario scenario_;
  bool lockstep_;
  std::vector<model::Model> models_;  ///< [0] the true model, then one per payload event
  std::size_t model_ = 0;
  std::vector<drive::Drive> drives_;
  std::vector<bool> event_started_, event_ended_;

  model::State x_;
  model::DynamicsData d_;  ///< the dynamics at x_ with models_[d_model_]
  std::size_t d_model_ = 0;
  double substep_t0_s_ = 0;                ///< the start of the substep being integrated [s]
  Vec6 f_substep0_ = Vec6::Zero();         ///< the actuators' forces at that start [N]
  std::array<bool, 6> stage_saturated_{};  ///< legs at their limit at any RK4 stage of it
  double t_s_ = 0;
  bool released_ = false, cycle_ = false;
  std::int64_t release_ns_ = 0, now_ns_ = 0;
  std::int64_t sync_arrival_ns_ = 0;     ///< Truth::sync_arrival_ns
  double sample_lag_s_ = 0;              ///< Truth::lag_s
  bool behind_ = false;                  ///< the last poll() ended with the physics behind
  double behind_lag0_s_ = 0;             ///< the lag when it began to be behind [s]
  bool overrun_reported_ = false;        ///< the EMCY of this overrun episode is out
  std::int64_t caught_up_since_ns_ = 0;  ///< since when poll() has kept up (ends an episode)
  Vec6 wrench_ = Vec6::Zero();
  Vec6 f_act_ = Vec6::Zero();  ///< actuator forces [N]
  std::array<drive::ForceCommand, 6> cmd_{};
  struct LegStop {  ///< a stop on the drive's ramp, from its start
    double t0_s = 0, v0_m_per_s = 0, L0_m = 0;
    double f0_N = 0;  ///< the actuator's force when the brake closed [N]
    double decel_m_per_s2 = 0;
    double rampEnd() const { return t0_s + std::abs(v0_m_per_s) / decel_m_per_s2; }
  };
  std::array<LegStop, 6> stop_{};
  struct Brake {
    bool commanded = false;  ///< commanded closed
    bool closed = false;     ///< mechanically closed (holding or slipping)
    bool slipping = false;
    double switch_at_s = 0;   ///< when the commanded state takes effect [s]
    double lock_m = 0;        ///< the leg length a holding brake keeps [m]
    double slip_start_m = 0;  ///< leg length where the slip began [m]
    double force_N = 0;       ///< last evaluated brake force [N]
  };
  std::array<Brake, 6> brake_{};
  double h_s_ = 1e-4;  ///< the substep being integrated (the brake constraint's time scale) [s]
  std::array<bool, 6> frozen_{};
  std::array<std::int32_t, 6> frozen_count_{};
  std::array<std::int32_t, 6> jump_counts_{};  ///< encoder_jump: added to the reported 0x6064
  PlantStats stats_;
};

}  // namespace stewart::plant
