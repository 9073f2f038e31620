// The plant's cycle and physics. At SYNC k: the physics reaches SYNC k (lockstep: exactly one
// 0x1006 period; realtime: the wall time), the scenario's events due are applied, each drive
// applies the RPDO of cycle k-1, samples its encoder and sends its TPDOs.
#include "stewart/plant/plant.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "stewart/can/codec.hpp"

namespace stewart::plant {
namespace {

constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

drive::DriveSettings settingsOf(const config::PlantConfig& p, bool lockstep, bool fd) {
  drive::DriveSettings s;
  // In lockstep the master's SYNCs are the plant's clock: no wall-time SYNC loss.
  s.sync_timeout_periods = lockstep ? 0 : p.sync_timeout_periods;
  s.rpdo_timeout_periods = p.rpdo_timeout_periods;
  s.brake_close_delay_ns = static_cast<std::int64_t>(std::llround(p.brake_close_delay_s * 1e9));
  s.quick_stop_on_sync = lockstep;  // physics time, as everything else in lockstep
  s.fd = fd;
  return s;
}

/// The platform with a point mass `m` at `o` (platform frame): mass, COG and inertia combined.
model::Parameters withPayload(model::Parameters p, double m, const model::Vec3& o) {
  const double M = p.m_p + m;
  const model::Vec3 c = (p.m_p * p.r_p + m * o) / M;
  auto shift = [](double mass, const model::Vec3& r) {
    return (mass * (r.squaredNorm() * model::Mat3::Identity() - r * r.transpose())).eval();
  };
  p.I_p = p.I_p + shift(p.m_p, p.r_p - c) + shift(m, o - c);
  p.m_p = M;
  p.r_p = c;
  return p;
}

}  // namespace

std::int32_t Plant::encoderCount(double L_m, double zero_m, double resolution_m) {
  const double c = std::round((L_m - zero_m) / resolution_m);
  return static_cast<std::int32_t>(std::clamp(c, -2147483648.0, 2147483647.0));
}

Plant::Plant(const config::RigConfig& rig, const config::Scenario& scenario, bool lockstep,
             can::Transport& tx)
    : rig_(rig), scenario_(scenario), lockstep_(lockstep) {
  models_.emplace_back(rig.truth);
  model::Parameters p = rig.truth;
  for (const auto& e : scenario.events) {
    if (e.kind == config::ScenarioEvent::Kind::kPayload) {
      p = withPayload(p, e.mass_kg, e.offset_m);
      models_.emplace_back(p);
    }
  }
  const auto settings = settingsOf(rig.plant, lockstep, rig.bus.kind == config::BusKind::kFd);
  drives_.reserve(6);
  for (std::uint8_t n = 1; n <= 6; ++n) drives_.emplace_back(n, settings, tx);
  event_started_.assign(scenario.events.size(), false);
  event_ended_.assign(scenario.events.size(), false);
  x_.pose = rig.truth.home;
  x_.twist.setZero();
  model::computeDynamics(models_[0], x_.pose, x_.twist, d_);
}

void Plant::powerOn(std::int64_t now_ns) {
  now_ns_ = now_ns;
  for (auto& d : drives_) d.powerOn(now_ns);
}

void Plant::onFrame(const can::Frame& f, std::int64_t now_ns) {
  now_ns_ = now_ns;
  if (!f.error && !f.extended && !f.rtr && f.id == can::cob::kSync) {
    if (const auto s = can::decodeSync(f))
      onSync(s->counter, now_ns);
    else
      for (auto& d : drives_) d.onBadSync();  // e.g. no counter although 0x1019 = 240
    return;
  }
  for (auto& d : drives_) d.onFrame(f, now_ns);
}

void Plant::applyEvents(double t_s, std::int64_t now_ns) {
  using K = config::ScenarioEvent::Kind;
  std::size_t payloads = 0;
  for (std::size_t k = 0; k < scenario_.events.size(); ++k) {
    const auto& e = scenario_.events[k];
    if (e.kind == K::kPayload) ++payloads;
    const bool due = t_s + 1e-12 >= e.at_s;
    const bool over = e.duration_s > 0 && t_s + 1e-12 >= e.at_s + e.duration_s;
    if (!due || event_ended_[k]) continue;
    const bool start = !event_started_[k];
    event_started_[k] = true;
    if (start) ++stats_.events_applied;
    drive::Drive* dr = e.node >= 1 ? &drives_[static_cast<std::size_t>(e.node - 1)] : nullptr;
    const bool on = !over;
    if (over) event_ended_[k] = true;
    if (!start && !over) continue;
    // Begun and over at the same check (shorter than the step that reached it): no effect.
    // (Payloads and faults have no duration_s: the loader refuses one.)
    if (start && over) continue;
    switch (e.kind) {
      case K::kWrench: wrench_ += on ? e.wrench : Vec6(-e.wrench); break;
      case K::kPayload: model_ = payloads; break;
      case K::kMuteHeartbeat: dr->setHeartbeatMuted(on); break;
      case K::kDropTpdo: dr->setTpdoDropped(on); break;
      case K::kFreezeEncoder: {
        const auto i = static_cast<std::size_t>(e.node - 1);
        frozen_[i] = on;
        frozen_count_[i] = encoderCount(d_.kin.L(static_cast<int>(i)),
                                        rig_.legs.zero_length_m(static_cast<int>(i)),
                                        rig_.drive.encoder_resolution_m);
        break;
      }
      case K::kDriveFault:
        if (on) dr->raiseFault(e.code, now_ns);
        break;
    }
  }
}

void Plant::takeCommands() {
  for (std::size_t i = 0; i < 6; ++i) {
    const drive::ForceCommand c = drives_[i].force();
    if (c.mode == drive::ForceCommand::Mode::kStop && cmd_[i].mode != c.mode) {
      const int ii = static_cast<int>(i);
      stop_[i] = LegStop{t_s_, d_.Ldot(ii), d_.kin.L(ii), f_act_(ii),
                         c.decel_inc_per_s2 * rig_.drive.encoder_resolution_m};
    }
    cmd_[i] = c;
  }
}

double Plant::actuatorForce(const model::DynamicsData& d, double t_s, int i) const {
  const auto& c = cmd_[static_cast<std::size_t>(i)];
  if (c.mode != drive::ForceCommand::Mode::kStop) return f_act_(i);
  // The drive's own loop: a position and velocity reference that decelerate at 0x6085 from the
  // leg's state when the stop began to standstill, then hold; the force it had then is the
  // loop's starting output (bumpless), so a leg held against its load stays held.
  const config::PlantConfig& pc = rig_.plant;
  const LegStop& s = stop_[static_cast<std::size_t>(i)];
  const double dir = s.v0_m_per_s >= 0.0 ? 1.0 : -1.0;
  const double tau = std::min(std::max(0.0, t_s - s.t0_s), s.rampEnd() - s.t0_s);
  const double v_ref = s.v0_m_per_s - dir * s.decel_m_per_s2 * tau;
  const double L_ref = s.L0_m + s.v0_m_per_s * tau - 0.5 * dir * s.decel_m_per_s2 * tau * tau;
  return std::clamp(s.f0_N + pc.stop_loop_stiffness_N_per_m * (L_ref - d.kin.L(i)) +
                        pc.stop_loop_damping_N_s_per_m * (v_ref - d.Ldot(i)),
                    -c.max_force_N, c.max_force_N);
}

Vec6 Plant::legForces(const model::DynamicsData& d, double t_s) const {
  const config::PlantConfig& pc = rig_.plant;
  Vec6 f;
  for (int i = 0; i < 6; ++i) {
    double fi = actuatorForce(d, t_s, i);
    // Mechanical end stops: spring and damper while beyond either end, pushing only.
    const double lo = rig_.legs.zero_length_m(i), hi = lo + rig_.legs.stroke_m(i);
    const double k = pc.end_stop_stiffness_N_per_m, c_es = pc.end_stop_damping_N_s_per_m;
    if (d.kin.L(i) < lo) fi += std::max(0.0, k * (lo - d.kin.L(i)) - c_es * d.Ldot(i));
    if (d.kin.L(i) > hi) fi -= std::max(0.0, k * (d.kin.L(i) - hi) + c_es * d.Ldot(i));
    f(i) = fi;
  }
  return f;
}

Vec6 Plant::brakeForces(const model::DynamicsData& d, const Vec6& f, const Vec6& w,
                        std::array<bool, 6>* slips) const {
  // Joint space: A Lddot + B = f + f_brake + H^-1 w. A holding brake i keeps L_i: its force is
  // what makes Lddot_i = -2 k Ldot_i - k^2 (L_i - lock_i), which is 0 at the lock (Baumgarte's
  // stabilisation of the constraint, k = 1 / (2 h): drift from the integrator decays over a few
  // substeps and RK4 stays stable, h k = 0.5). Solved for all holding brakes at once; a brake
  // that would need more than its holding force gives exactly that force (it begins to slip)
  // and the others are solved again. A slipping brake resists the motion with its holding force.
  const double F = rig_.plant.brake_holding_force_N;
  Vec6 fb = Vec6::Zero();
  std::array<bool, 6> hold{};
  for (std::size_t i = 0; i < 6; ++i) {
    const Brake& b = brake_[i];
    if (!b.closed) continue;
    if (b.slipping)
      fb(static_cast<int>(i)) = -b.slip_dir * F;
    else
      hold[i] = true;
  }
  if (slips) slips->fill(false);
  if (std::none_of(hold.begin(), hold.end(), [](bool x) { return x; })) return fb;
  const model::Mat6 Ainv = d.A.ldlt().solve(model::Mat6::Identity());
  const Vec6 free_acc = Ainv * (f + fb + d.H_lu.solve(w) - d.B);
  const double k = 0.5 / h_s_;
  for (int pass = 0; pass < 6; ++pass) {
    model::Mat6 M = Ainv;
    Vec6 rhs = Vec6::Zero();
    const Vec6 acc = free_acc + Ainv * fb;  // with the slipping forces found so far
    for (int i = 0; i < 6; ++i) {
      if (hold[static_cast<std::size_t>(i)]) {
        const Brake& b = brake_[static_cast<std::size_t>(i)];
        rhs(i) = -2.0 * k * d.Ldot(i) - k * k * (d.kin.L(i) - b.lock_m) - acc(i);
      } else {
        M.row(i).setZero();
        M.col(i).setZero();
        M(i, i) = 1.0;
      }
    }
    const Vec6 lambda = M.ldlt().solve(rhs);
    bool again = false;
    for (int i = 0; i < 6; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      if (!hold[ui]) continue;
      if (std::abs(lambda(i)) > F) {
        hold[ui] = false;
        fb(i) = lambda(i) > 0.0 ? F : -F;
        if (slips) (*slips)[ui] = true;
        again = true;
      }
    }
    if (!again) {
      for (int i = 0; i < 6; ++i)
        if (hold[static_cast<std::size_t>(i)]) fb(i) = lambda(i);
      return fb;
    }
  }
  return fb;
}

void Plant::switchBrakes() {
  const config::PlantConfig& pc = rig_.plant;
  if (!(pc.brake_holding_force_N > 0.0)) return;  // a rig without brakes
  for (std::size_t i = 0; i < 6; ++i) {
    Brake& b = brake_[i];
    // Closed while the power stage is off, and once a stop's ramp has reached standstill (the
    // drive holds the leg until the brake has closed, drive.hpp DriveSettings).
    const bool want = cmd_[i].mode == drive::ForceCommand::Mode::kOff ||
                      (cmd_[i].mode == drive::ForceCommand::Mode::kStop &&
                       t_s_ + 1e-12 >= stop_[i].rampEnd());
    if (want != b.commanded) {
      b.commanded = want;
      b.switch_at_s = t_s_ + (want ? pc.brake_close_delay_s : pc.brake_release_delay_s);
    }
    if (b.commanded != b.closed && t_s_ + 1e-12 >= b.switch_at_s) {
      b.closed = b.commanded;
      b.slipping = false;
      b.force_N = 0.0;
      if (b.closed) {
        b.lock_m = d_.kin.L(static_cast<int>(i));
        ++stats_.brake_closings;
      }
    }
  }
}

void Plant::updateBrakes(double h_s) {
  (void)h_s;
  std::array<bool, 6> slips{};
  const Vec6 f = legForces(d_, t_s_);
  const Vec6 fb = brakeForces(d_, f, wrench_ + padWrench(d_), &slips);
  for (std::size_t i = 0; i < 6; ++i) {
    Brake& b = brake_[i];
    const int ii = static_cast<int>(i);
    if (!b.closed) continue;
    b.force_N = fb(ii);
    if (b.slipping) {
      stats_.brake_slip_max_m =
          std::max(stats_.brake_slip_max_m, std::abs(d_.kin.L(ii) - b.slip_start_m));
      if (d_.Ldot(ii) * b.slip_dir <= 0.0) {  // came to rest (or reversed): holds again
        b.slipping = false;
        b.lock_m = d_.kin.L(ii);
      }
    } else if (slips[i]) {
      b.slipping = true;
      b.slip_dir = fb(ii) > 0.0 ? -1.0 : 1.0;  // the brake pushes against the motion
      b.slip_start_m = b.lock_m;
      ++stats_.brake_slips;
    }
  }
}

Vec6 Plant::padWrench(const model::DynamicsData& d) const {
  // Rest pads under the platform joints: A_i = b_i + l_i, velocity v + omega x (R a_i); a
  // spring and damper normal to the pads, viscous drag along them.
  const config::PlantConfig& pc = rig_.plant;
  Vec6 w = Vec6::Zero();
  const model::Vec3 v = d.twist.head<3>(), omega = d.twist.tail<3>();
  const auto& b = models_[model_].params().b;
  for (std::size_t i = 0; i < 6; ++i) {
    const double z = b[i](2) + d.kin.l[i](2);
    if (z >= pc.rest_pad_z_m) continue;
    const model::Vec3 vA = v + omega.cross(d.kin.Ra[i]);
    const double fz = std::max(0.0, pc.end_stop_stiffness_N_per_m * (pc.rest_pad_z_m - z) -
                                        pc.end_stop_damping_N_s_per_m * vA(2));
    // Pad friction as a viscous drag on the sliding velocity, while pressed.
    const double c_t = fz > 0.0 ? pc.end_stop_damping_N_s_per_m : 0.0;
    const model::Vec3 F(-c_t * vA(0), -c_t * vA(1), fz);
    w.head<3>() += F;
    w.tail<3>() += d.kin.Ra[i].cross(F);  // moment about the platform origin
  }
  return w;
}

void Plant::substep(double h) {
  applyEvents(t_s_, now_ns_);
  h_s_ = h;
  switchBrakes();
  const bool braked =
      std::any_of(brake_.begin(), brake_.end(), [](const Brake& b) { return b.closed; });
  const double tau = rig_.plant.actuator_time_constant_s;
  for (std::size_t i = 0; i < 6; ++i) {
    if (cmd_[i].mode == drive::ForceCommand::Mode::kOff)
      f_act_(static_cast<int>(i)) = 0.0;
    else if (cmd_[i].mode == drive::ForceCommand::Mode::kTarget && tau == 0.0)
      f_act_(static_cast<int>(i)) = cmd_[i].target_N;
  }
  const model::Model& m = models_[model_];
  // The wrench law runs after the force law at each stage, on the same evaluated dynamics d_.
  x_ = model::rk4Step(
      m, x_, t_s_, h,
      [&](double t, const model::DynamicsData& dd) {
        Vec6 f = legForces(dd, t);
        if (braked) f += brakeForces(dd, f, wrench_ + padWrench(dd), nullptr);
        return f;
      },
      [&](double) { return (wrench_ + padWrench(d_)).eval(); }, d_);
  t_s_ += h;
  ++stats_.substeps;
  model::computeDynamics(m, x_.pose, x_.twist, d_);
  for (std::size_t i = 0; i < 6; ++i) {
    const int ii = static_cast<int>(i);
    if (cmd_[i].mode == drive::ForceCommand::Mode::kTarget && tau > 0.0)
      f_act_(ii) = cmd_[i].target_N + (f_act_(ii) - cmd_[i].target_N) * std::exp(-h / tau);
  }
  {
    for (int i = 0; i < 6; ++i)
      if (cmd_[static_cast<std::size_t>(i)].mode == drive::ForceCommand::Mode::kStop)
        f_act_(i) = actuatorForce(d_, t_s_, i);
  }
  if (braked) updateBrakes(h);
  if (!x_.pose.allFinite() || !x_.twist.allFinite())
    throw std::runtime_error(
        "the plant's state is no longer finite at t = " + std::to_string(t_s_) + " s (diverged)");
}

void Plant::onSync(std::uint8_t counter, std::int64_t now_ns) {
  ++stats_.syncs;
  if (released_) {
    if (lockstep_) {
      const std::int64_t T_ns = drives_[0].cyclePeriodNs();
      for (const auto& d : drives_)
        if (d.cyclePeriodNs() != T_ns) {
          ++stats_.cycle_mismatch;
          break;
        }
      const double T = static_cast<double>(T_ns) * 1e-9;
      const int n = std::max(1, static_cast<int>(std::lround(T / rig_.plant.substep_s)));
      for (int s = 0; s < n; ++s) substep(T / n);
    } else {
      poll(now_ns);
    }
  }
  applyEvents(t_s_, now_ns);
  const double res = rig_.drive.encoder_resolution_m;
  for (std::size_t i = 0; i < 6; ++i) {
    const int ii = static_cast<int>(i);
    drive::Sample s;
    s.position = frozen_[i] ? frozen_count_[i]
                            : encoderCount(d_.kin.L(ii), rig_.legs.zero_length_m(ii), res);
    s.velocity = static_cast<std::int32_t>(
        std::clamp(std::round(d_.Ldot(ii) / res), -2147483648.0, 2147483647.0));
    const double rated_N = drives_[i].od().get(drive::obj::kRatedForce) / 1000.0;
    s.force_actual = static_cast<std::int16_t>(
        std::clamp(std::round(f_act_(ii) / rated_N * 1000.0), -32768.0, 32767.0));
    drives_[i].onSync(counter, now_ns, s);
  }
  takeCommands();
  if (!released_) {
    bool all = true;
    for (const auto& d : drives_) all = all && d.powerState() == drive::State::kOperationEnabled;
    if (all) {
      released_ = true;  // brakes off: from here on the platform moves (docs/plant.md)
      release_ns_ = now_ns;
      // The brake opens after the drive's brake-release delay, by which the current loop has
      // settled: the actuators start at their targets, not at zero.
      for (std::size_t i = 0; i < 6; ++i)
        if (cmd_[i].mode == drive::ForceCommand::Mode::kTarget)
          f_act_(static_cast<int>(i)) = cmd_[i].target_N;
      t_s_ = 0.0;
      applyEvents(0.0, now_ns);
    }
  }
  cycle_ = true;
}

void Plant::poll(std::int64_t now_ns) {
  now_ns_ = now_ns;
  for (auto& d : drives_) d.poll(now_ns);
  takeCommands();
  if (released_ && !lockstep_) {
    const double target = static_cast<double>(now_ns - release_ns_) * 1e-9;
    const double h = rig_.plant.substep_s;
    stats_.realtime_lag_max_s = std::max(stats_.realtime_lag_max_s, target - t_s_ - h);
    while (t_s_ + h <= target + 1e-12) substep(h);
  }
}

std::int64_t Plant::nextDeadline() const {
  std::int64_t t = kNever;
  for (const auto& d : drives_) t = std::min(t, d.nextDeadline());
  if (released_ && !lockstep_)
    t = std::min(t, release_ns_ + static_cast<std::int64_t>(
                                      std::llround((t_s_ + rig_.plant.substep_s) * 1e9)));
  return t;
}

Truth Plant::truth() {
  Truth o;
  o.t_s = t_s_;
  o.pose = x_.pose;
  o.twist = x_.twist;
  o.L = d_.kin.L;
  o.Ldot = d_.Ldot;
  o.force_N = f_act_;
  o.kinetic_J = model::kineticEnergy(d_);
  o.potential_J = model::gravitationalEnergy(models_[model_], d_.kin, x_.pose);
  for (std::size_t i = 0; i < 6; ++i) {
    o.drive_state[i] = drives_[i].powerState();
    const Brake& b = brake_[i];
    o.brake[i] = !b.closed ? BrakeState::kOpen
                 : b.slipping ? BrakeState::kSlipping
                              : BrakeState::kHolding;
    o.brake_force_N(static_cast<int>(i)) = b.closed ? b.force_N : 0.0;
  }
  return o;
}

}  // namespace stewart::plant
