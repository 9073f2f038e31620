#include "stewart/sil/sil_rig.hpp"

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
      ctl_.onFrame(f, now_);
      moved = true;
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

const controller::CycleRecord& SilRig::cycle() {
  tick(now_ + (grid_ == 0 ? 0 : ctl_.settings().period_ns));
  ctl_.beginCycle(now_, grid_++);
  pump();
  const controller::CycleRecord& r = ctl_.endCycle(now_);
  pump();
  return r;
}

}  // namespace stewart::sil
