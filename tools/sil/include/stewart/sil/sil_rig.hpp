// The whole rig in one process: firmware's Controller and plant_sim's Plant (lockstep) on one
// in-memory bus, with simulated time. Frames move in the order a lockstep HIL run sends them:
// RPDOs of cycle k, then SYNC k+1, the six TPDOs, the law. stewart-sil and the tests use it.
#pragma once

#include <cstdint>

#include "stewart/can/memory_bus.hpp"
#include "stewart/controller/controller.hpp"
#include "stewart/plant/plant.hpp"

namespace stewart::sil {

class SilRig {
 public:
  /// `nominal` and `trajectory` must outlive the rig.
  SilRig(const config::RigConfig& rig, const config::Scenario& scenario,
         const controller::Settings& settings, const model::Model& nominal,
         const control::Trajectory& trajectory);

  /// Power-on, NMT reset, boot-ups and the SDO configuration, in 1 ms steps of simulated time.
  /// False if the controller failed (its error() says why).
  bool boot();
  /// One cycle: the period elapses, SYNC, TPDOs, the controller's step, RPDOs.
  const controller::CycleRecord& cycle();
  /// Simulated time passes without SYNC (e.g. to let a heartbeat time out) [ns].
  void idle(std::int64_t dt_ns);

  controller::Controller& controller() { return ctl_; }
  plant::Plant& plant() { return plant_; }
  std::int64_t now() const { return now_; }

 private:
  void pump();
  void tick(std::int64_t t_ns);

  can::MemoryBus bus_;
  can::MemoryEndpoint& ctrl_ep_;
  can::MemoryEndpoint& plant_ep_;
  plant::Plant plant_;
  controller::Controller ctl_;
  std::int64_t now_ = 0, grid_ = 0;
};

}  // namespace stewart::sil
