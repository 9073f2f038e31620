#include "stewart/sil/sil_rig.hpp"

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <utility>

#include "stewart/can/messages.hpp"
#include "stewart/linux/bus_frames.hpp"

namespace stewart::sil {

SilRig::SilRig(const config::RigConfig& rig, const config::Scenario& scenario,
               const controller::Settings& settings, const model::Model& nominal,
               const control::Trajectory& trajectory, const config::FaultRules& faults,
               std::function<void(const faultbridge::Injection&)> on_injection)
    // As the rig's sockets: the controller's and the plant's take FD frames on an FD bus only,
    // stewart-faultbridge's always (a rule may turn a frame into one, which they then never see).
    : ctrl_ep_(ctrl_bus_.attach(4096, rig.bus.kind == config::BusKind::kFd)),
      bridge_ctrl_ep_(ctrl_bus_.attach(4096, /*fd=*/true)),
      plant_ep_(plant_bus_.attach(4096, rig.bus.kind == config::BusKind::kFd)),
      bridge_plant_ep_(plant_bus_.attach(4096, /*fd=*/true)),
      plant_(rig, scenario, /*lockstep=*/true, plant_ep_),
      ctl_(nominal, settings, trajectory, ctrl_ep_),
      bridge_(faults, bridge_ctrl_ep_, bridge_plant_ep_, std::move(on_injection)) {}

void SilRig::pump() {
  constexpr auto kNow = std::chrono::nanoseconds::zero();
  can::Frame f;
  bool moved = true;
  while (moved) {
    moved = false;
    while (plant_ep_.receive(f, kNow) == can::ReceiveStatus::kFrame) {
      plant_.onFrame(f, now_);
      moved = true;
    }
    while (bridge_plant_ep_.receive(f, kNow) == can::ReceiveStatus::kFrame) {
      bridge_.onFrame(faultbridge::Side::kPlant, f, now_);
      moved = true;
    }
    while (bridge_ctrl_ep_.receive(f, kNow) == can::ReceiveStatus::kFrame) {
      bridge_.onFrame(faultbridge::Side::kController, f, now_);
      moved = true;
    }
    while (ctrl_ep_.receive(f, kNow) == can::ReceiveStatus::kFrame) {
      moved = true;
      const int node = static_cast<int>(f.id) - static_cast<int>(can::cob::kTpdo1);
      if (late_tpdo_nodes_ != 0 && !f.rtr && !f.extended && node >= 1 && node <= 6 &&
          ((late_tpdo_nodes_ >> (node - 1)) & 1u)) {
        late_.push_back(f);
        continue;
      }
      linux_rt::deliverFrame(ctl_, f, now_);
    }
  }
}

void SilRig::tick(std::int64_t t_ns) {
  now_ = t_ns;
  ctrl_bus_.setTime(now_);
  plant_bus_.setTime(now_);
  plant_.poll(now_);
  ctl_.poll(now_);
  bridge_.poll(now_);
  pump();
}

void SilRig::stepToDeadline() {
  const std::int64_t d = bridge_.nextDeadline();
  tick(std::max(d, now_));
  // poll() sends everything due by then, so the next deadline is later; one that is not would
  // spin the caller forever.
  if (bridge_.nextDeadline() <= d)
    throw std::logic_error("SilRig: the fault bridge's deadline did not move past its poll()");
}

void SilRig::advanceTo(std::int64_t t_ns) {
  while (bridge_.nextDeadline() < t_ns) stepToDeadline();
  tick(t_ns);
}

bool SilRig::boot() {
  plant_.powerOn(now_);
  ctl_.startBoot(now_);
  pump();
  while (!ctl_.cyclic() && !ctl_.finished()) advanceTo(now_ + 1'000'000);
  return ctl_.state() != controller::RunState::kFailed;
}

void SilRig::idle(std::int64_t dt_ns) {
  advanceTo(now_ + dt_ns);
}

void SilRig::stall(int periods, std::uint8_t late_tpdo_nodes, bool across_sync) {
  if (periods < 0) throw std::invalid_argument("SilRig::stall: periods must be >= 0");
  const std::int64_t T_ns = ctl_.settings().period_ns;
  plant_.coast(static_cast<double>(periods) * static_cast<double>(T_ns) * 1e-9);
  advanceTo(now_ + periods * T_ns);
  grid_ += periods;
  late_tpdo_nodes_ = late_tpdo_nodes;
  across_sync_ = across_sync && late_tpdo_nodes != 0;
}

const controller::CycleRecord& SilRig::cycle() {
  advanceTo(now_ + (grid_ == 0 ? 0 : ctl_.settings().period_ns));
  ctl_.beginCycle(now_, grid_++);
  const std::int64_t sync_ns = now_;
  // The last cycle's late answers that crossed this SYNC arrive first.
  for (const can::Frame& f : crossed_) ctl_.onFrame(f, now_);
  crossed_.clear();
  pump();
  // Lockstep: TPDOs the bridge holds back (a delay, a reorder) arrive at their time, and the
  // law waits for them up to kLockstepWaitNs, as stewart-controller --clock lockstep does; one
  // that nothing holds back is missing at once (the controller would wait in vain).
  while (!ctl_.inputsComplete() && bridge_.nextDeadline() <= sync_ns + controller::kLockstepWaitNs)
    stepToDeadline();
  const controller::CycleRecord& r = ctl_.endCycle(now_);
  if (late_tpdo_nodes_ != 0 && across_sync_) {
    // They go out after the next SYNC; the answers to it are held back in its cycle.
    crossed_.swap(late_);
    across_sync_ = false;
  } else if (late_tpdo_nodes_ != 0) {
    // The held-back TPDOs arrive now, after the law and before the next SYNC.
    late_tpdo_nodes_ = 0;
    for (const can::Frame& f : late_) ctl_.onFrame(f, now_);
    late_.clear();
  }
  pump();
  return r;
}

}  // namespace stewart::sil
