// The plant: the platform's true dynamics (RK4, fixed substeps), six emulated drives on one
// transport, their actuators (per-mille target, force limit, first-order lag), encoders
// (quantised to the resolution), the mechanical end stops and a scenario of disturbances and
// faults. Time is passed in (CLOCK_MONOTONIC ns); the process (src/main.cpp) owns the clock.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "stewart/can/transport.hpp"
#include "stewart/config/config.hpp"
#include "stewart/drive/drive.hpp"
#include "stewart/model/integrator.hpp"

namespace stewart::plant {

using model::Vec6;

/// The plant's true state, once per SYNC (published on LCM as plant_truth_t).
struct Truth {
  double t_s = 0;  ///< plant time since release [s]
  Vec6 pose = Vec6::Zero(), twist = Vec6::Zero();
  Vec6 L = Vec6::Zero(), Ldot = Vec6::Zero();  ///< [m], [m/s]
  Vec6 force_N = Vec6::Zero();                 ///< applied by the actuators (no end stops) [N]
  double kinetic_J = 0, potential_J = 0;
  std::array<drive::State, 6> drive_state{};
};

struct PlantStats {
  std::uint64_t syncs = 0, substeps = 0, events_applied = 0;
  std::uint64_t cycle_mismatch = 0;  ///< SYNCs at which the drives' 0x1006 differed
  double realtime_lag_max_s = 0;     ///< largest wall-time lead over the physics (realtime)
};

class Plant {
 public:
  /// `lockstep`: exactly one period 0x1006 of physics per SYNC; else physics follows the time
  /// passed to poll(). Throws std::invalid_argument for a scenario that names a missing node.
  Plant(const config::RigConfig& rig, const config::Scenario& scenario, bool lockstep,
        can::Transport& tx);

  void powerOn(std::int64_t now_ns);
  /// Every frame from the bus; SYNC runs the cycle (advance, sample, TPDOs, apply RPDOs).
  void onFrame(const can::Frame& f, std::int64_t now_ns);
  /// Timers of the drives; in realtime also the physics up to `now_ns`.
  void poll(std::int64_t now_ns);
  std::int64_t nextDeadline() const;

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

  /// Encoder count of a leg length: round((L - zero) / resolution), saturated to i32.
  static std::int32_t encoderCount(double L_m, double zero_m, double resolution_m);

 private:
  void onSync(std::uint8_t counter, std::int64_t now_ns);
  void substep(double h_s);
  void applyEvents(double t_s, std::int64_t now_ns);
  Vec6 legForces(const model::DynamicsData& d) const;
  Vec6 padWrench(const model::DynamicsData& d) const;

  config::RigConfig rig_;
  config::Scenario scenario_;
  bool lockstep_;
  std::vector<model::Model> models_;  ///< [0] the true model, then one per payload event
  std::size_t model_ = 0;
  std::vector<drive::Drive> drives_;
  std::vector<bool> event_started_, event_ended_;

  model::State x_;
  model::DynamicsData d_;
  double t_s_ = 0;
  bool released_ = false, cycle_ = false;
  std::int64_t release_ns_ = 0, now_ns_ = 0;
  Vec6 wrench_ = Vec6::Zero();
  Vec6 f_act_ = Vec6::Zero();  ///< actuator forces [N]
  std::array<drive::ForceCommand, 6> cmd_{};
  std::array<bool, 6> frozen_{};
  std::array<std::int32_t, 6> frozen_count_{};
  PlantStats stats_;
};

}  // namespace stewart::plant
