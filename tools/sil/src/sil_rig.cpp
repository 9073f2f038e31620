#include "stewart/sil/sil_rig.hpp"

#include <stdexcept>

#include "stewart/can/messages.hpp"

namespace stewart::sil {

SilRig::SilRig(const config::RigConfig& rig, const config::Scenario& scenario,
               const controller::Settings& settings, const model::Model& nominal,
               const control::Trajectory& trajectory)
    : ctrl_ep_(bus_.attach(4096)),
      plant_ep_(bus_.attach(4096)),
      plant_(rig, scenario, /*lockstep=*/true, plant_ep_),
      ctl_(nominal, settings, trajectory, ctrl_ep_) {}

void SilRig::pump() {
  can::Frame f;
  bool moved = true;
  while (moved) {
    moved = false;
    while (plant_ep_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      plant_.onFrame(f, now_);
      moved = true;
    }
    while (ctrl_ep_.receive(f, std::chrono::nanoseconds::zero()) == can::ReceiveStatus::kFrame) {
      moved = true;
      const int node = static_cast<int>(f.id) - static_cast<int>(can::cob::kTpdo1);
      if (late_tpdo_nodes_ != 0 && !f.rtr && !f.extended && node >= 1 && node <= 6 &&
          ((late_tpdo_nodes_ >> (node - 1)) & 1u)) {
        late_.push_back(f);
        continue;
      }
      ctl_.onFrame(f, now_);
    }
  }
}

void SilRig::tick(std::int64_t t_ns) {
  now_ = t_ns;
  bus_.setTime(now_);
  plant_.poll(now_);
  ctl_.poll(now_);
  pump();
}

bool SilRig::boot() {
  plant_.powerOn(now_);
  ctl_.startBoot(now_);
  pump();
  while (!ctl_.cyclic() && !ctl_.finished()) tick(now_ + 1'000'000);
  return ctl_.state() != controller::RunState::kFailed;
}

void SilRig::idle(std::int64_t dt_ns) {
  tick(now_ + dt_ns);
}

void SilRig::stall(int periods, std::uint8_t late_tpdo_nodes, bool across_sync) {
  if (periods < 0) throw std::invalid_argument("SilRig::stall: periods must be >= 0");
  const std::int64_t T_ns = ctl_.settings().period_ns;
  plant_.coast(static_cast<double>(periods) * static_cast<double>(T_ns) * 1e-9);
  tick(now_ + periods * T_ns);
  grid_ += periods;
  late_tpdo_nodes_ = late_tpdo_nodes;
  across_sync_ = across_sync && late_tpdo_nodes != 0;
}

const controller::CycleRecord& SilRig::cycle() {
  tick(now_ + (grid_ == 0 ? 0 : ctl_.settings().period_ns));
  ctl_.beginCycle(now_, grid_++);
  // The last cycle's late answers that crossed this SYNC arrive first.
  for (const can::Frame& f : crossed_) ctl_.onFrame(f, now_);
  crossed_.clear();
  pump();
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
