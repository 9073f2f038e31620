// The whole rig in one process: firmware's Controller and plant_sim's Plant (lockstep), each on
// an in-memory bus of its own with stewart-faultbridge's Bridge between them (no rules: every
// frame crosses unchanged), in simulated time. Frames move in the order a lockstep HIL run sends
// them: RPDOs of cycle k, then SYNC k+1, the six TPDOs, the law. stewart-sil and the tests use it.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "stewart/can/memory_bus.hpp"
#include "stewart/controller/controller.hpp"
#include "stewart/faultbridge/bridge.hpp"
#include "stewart/plant/plant.hpp"

namespace stewart::sil {

class SilRig {
 public:
  /// `nominal` and `trajectory` must outlive the rig. `faults`: the bridge's rules (none: every
  /// frame crosses unchanged); `on_injection` is called for each application. Simulated time
  /// steps to each time the bridge has something due (a delayed frame, an injection), and in a
  /// cycle whose TPDOs are not all in the controller waits for what the bridge holds back, up
  /// to controller::kLockstepWaitNs after the SYNC, as stewart-controller --clock lockstep does.
  SilRig(const config::RigConfig& rig, const config::Scenario& scenario,
         const controller::Settings& settings, const model::Model& nominal,
         const control::Trajectory& trajectory, const config::FaultRules& faults = {},
         std::function<void(const faultbridge::Injection&)> on_injection = {});

  /// Power-on, NMT reset, boot-ups and the SDO configuration, in 1 ms steps of simulated time.
  /// False if the controller failed (its error() says why).
  bool boot();
  /// One cycle: the period elapses, SYNC, TPDOs, the controller's step, RPDOs.
  const controller::CycleRecord& cycle();
  /// Simulated time passes without SYNC (e.g. to let a heartbeat time out) [ns].
  void idle(std::int64_t dt_ns);
  /// A stall of the whole rig, as the TCG guest has them: the controller misses `periods` grid
  /// points (its next cycle() sends the SYNC that many periods late and counts the skip) while
  /// the platform moves on under the targets the drives apply; in that next cycle the TPDO1 of
  /// each node in `late_tpdo_nodes` (bit n-1 for node n) misses the deadline and reaches the
  /// controller after the cycle's law, before the SYNC after it (a plant catching up). With
  /// `across_sync` they come after that next SYNC instead, first in its cycle, and the same
  /// nodes' answers to it come after its law (a plant late two cycles in a row, whose late
  /// answer crossed the next SYNC on the bus: the hour-long realtime soak's cycle 51426).
  void stall(int periods, std::uint8_t late_tpdo_nodes, bool across_sync = false);

  controller::Controller& controller() { return ctl_; }
  plant::Plant& plant() { return plant_; }
  const faultbridge::Bridge& bridge() const { return bridge_; }
  /// The counters of the four endpoints: the controller's and the bridge's on the controller's
  /// bus, the plant's and the bridge's on the plant's (what each sent, received, and lost to a
  /// full queue).
  struct Links {
    can::TransportStats controller, bridge_controller, plant, bridge_plant;
  };
  Links links() const {
    return {ctrl_ep_.stats(), bridge_ctrl_ep_.stats(), plant_ep_.stats(), bridge_plant_ep_.stats()};
  }
  std::int64_t now() const { return now_; }

 private:
  void pump();
  void tick(std::int64_t t_ns);
  /// Time runs to `t_ns`, stopping at each of the bridge's deadlines before it.
  void advanceTo(std::int64_t t_ns);
  /// Time runs to the bridge's next deadline (or stays, where it has passed) and polls.
  void stepToDeadline();

  can::MemoryBus ctrl_bus_, plant_bus_;
  can::MemoryEndpoint& ctrl_ep_;          ///< the controller's, on ctrl_bus_
  can::MemoryEndpoint& bridge_ctrl_ep_;   ///< the bridge's, on ctrl_bus_
  can::MemoryEndpoint& plant_ep_;         ///< the plant's, on plant_bus_
  can::MemoryEndpoint& bridge_plant_ep_;  ///< the bridge's, on plant_bus_
  plant::Plant plant_;
  controller::Controller ctl_;
  faultbridge::Bridge bridge_;
  std::int64_t now_ = 0, grid_ = 0;
  std::uint8_t late_tpdo_nodes_ = 0;  ///< stall(): TPDO1s held back in the next cycle
  std::vector<can::Frame> late_;      ///< the frames held back
  bool across_sync_ = false;          ///< stall(): late_ goes out after the next SYNC
  std::vector<can::Frame> crossed_;   ///< late answers to the last SYNC, out after this one
};

}  // namespace stewart::sil
