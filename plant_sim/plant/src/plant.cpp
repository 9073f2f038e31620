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
constexpr int kMaxTimersPerPoll = 64;  // each drive's watchdogs fire once per gap

drive::DriveSettings settingsOf(const config::PlantConfig& p, bool lockstep, bool fd,
                                double encoder_resolution_m) {
  drive::DriveSettings s;
  // 0x608F:1 of the emulated 1 mm screw; a resolution that does not divide 1 mm is rounded
  // there (the physics keeps the exact one; the rig file's loader bounds the resolution).
  s.encoder_increments_per_rev =
      static_cast<std::uint32_t>(std::max(1L, std::lround(1e-3 / encoder_resolution_m)));
  // In lockstep the master's SYNCs are the plant's clock: no wall-time SYNC loss.
  s.sync_timeout_periods = lockstep ? 0 : p.sync_timeout_periods;
  s.rpdo_timeout_periods = p.rpdo_timeout_periods;
  s.brake_close_delay_ns = static_cast<std::int64_t>(std::llround(p.brake_close_delay_s * 1e9));
  s.brake = p.brake_holding_force_N > 0.0;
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
  const auto settings = settingsOf(rig.plant, lockstep, rig.bus.kind == config::BusKind::kFd,
                                   rig.drive.encoder_resolution_m);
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

void Plant::onFrame(const can::Frame& f, std::int64_t now_ns, std::int64_t arrival_ns) {
  now_ns_ = now_ns;
  if (!f.error && !f.extended && !f.rtr && f.id == can::cob::kSync) {
    if (const auto s = can::decodeSync(f))
      onSync(s->counter, now_ns, std::min(arrival_ns, now_ns));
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
      case K::kEncoderJump:
        jump_counts_[static_cast<std::size_t>(e.node - 1)] =
            on ? static_cast<std::int32_t>(std::lround(e.jump_m / rig_.drive.encoder_resolution_m))
               : 0;
        break;
      case K::kDriveFault:
        if (on) dr->raiseFault(e.code, now_ns);
        break;
      case K::kSto: dr->setSafeTorqueOff(on); break;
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

double Plant::standstillSpeed(std::size_t i) const {
  return rig_.drive.encoder_resolution_m / (static_cast<double>(drives_[i].cyclePeriodNs()) * 1e-9);
}

bool Plant::followsRamp(std::size_t i) const {
  return cmd_[i].mode == drive::ForceCommand::Mode::kStop && !brake_[i].closed;
}

double Plant::actuatorForce(int i, double lag_decay) const {
  const auto ui = static_cast<std::size_t>(i);
  switch (cmd_[ui].mode) {
    case drive::ForceCommand::Mode::kOff: return 0.0;
    case drive::ForceCommand::Mode::kTarget: {
      const double target = cmd_[ui].target_N;
      return target + (f_substep0_(i) - target) * lag_decay;
    }
    case drive::ForceCommand::Mode::kStop:
      // On its ramp the constraint gives the force (constraintForces); on a closed brake the
      // drive keeps what it held when the brake closed, until it switches the power stage off.
      return brake_[ui].closed ? stop_[ui].f0_N : 0.0;
  }
  return 0.0;
}

Vec6 Plant::legForces(const model::DynamicsData& d, double t_s) const {
  const config::PlantConfig& pc = rig_.plant;
  // The lag's decay since the substep's start, the same for every leg (tau = 0: none; the
  // targets are then the forces, set at the substep's start).
  const double tau = pc.actuator_time_constant_s;
  const double decay = tau > 0.0 ? std::exp(-(t_s - substep_t0_s_) / tau) : 0.0;
  Vec6 f;
  for (int i = 0; i < 6; ++i) {
    double fi = actuatorForce(i, decay);
    // Mechanical end stops: spring and damper while beyond either end, pushing only.
    const double lo = rig_.legs.zero_length_m(i), hi = lo + rig_.legs.stroke_m(i);
    const double k = pc.end_stop_stiffness_N_per_m, c_es = pc.end_stop_damping_N_s_per_m;
    if (d.kin.L(i) < lo) fi += std::max(0.0, k * (lo - d.kin.L(i)) - c_es * d.Ldot(i));
    if (d.kin.L(i) > hi) fi -= std::max(0.0, k * (d.kin.L(i) - hi) + c_es * d.Ldot(i));
    f(i) = fi;
  }
  return f;
}

Vec6 Plant::constraintForces(const model::DynamicsData& d, double t_s, double ramp_from_s,
                             const Vec6& f, const Vec6& w, std::array<bool, 6>* saturated) const {
  // Joint space: A Lddot + B = f + lambda + H^-1 w. A constrained leg i follows a reference
  // (L_r, v_r, a_r): a leg on its drive's quick stop ramp (the drive's loop, idealised as much
  // faster than the platform: exact tracking up to its force limit 0x6072), or a holding brake
  // (its lock length, at rest, up to the holding force). lambda makes
  // Lddot_i = a_r - 2 k (Ldot_i - v_r) - k^2 (L_i - L_r): exactly the reference when on it, and
  // drift from the integrator decays over a few substeps (Baumgarte's stabilisation, k = 1/(2h):
  // RK4 stays stable, h k = 0.5, at any substep). All constrained legs are solved at once; a leg
  // that would need more than its limit gets exactly its limit (a brake then slips, a drive
  // saturates) and the others are solved again.
  const config::PlantConfig& pc = rig_.plant;
  std::array<bool, 6> on{};
  Vec6 a_des = Vec6::Zero(), limit = Vec6::Zero();
  const double k = 0.5 / h_s_;
  for (std::size_t u = 0; u < 6; ++u) {
    const int i = static_cast<int>(u);
    double L_r = 0, v_r = 0, a_r = 0;
    if (followsRamp(u)) {
      const LegStop& s = stop_[u];
      const double dir = s.v0_m_per_s >= 0.0 ? 1.0 : -1.0;
      const double tau = std::max(0.0, t_s - s.t0_s);
      const double tau_r = std::min(tau, s.rampEnd() - s.t0_s);
      v_r = s.v0_m_per_s - dir * s.decel_m_per_s2 * tau_r;
      a_r = s.rampEnd() > ramp_from_s + 1e-12 ? -dir * s.decel_m_per_s2 : 0.0;
      limit(i) = cmd_[u].max_force_N;
    } else if (brake_[u].closed) {
      L_r = brake_[u].lock_m;
      limit(i) = pc.brake_holding_force_N;
    } else {
      continue;
    }
    on[u] = true;
    // The ramp is a velocity profile (CiA 402's "slow down on the quick stop ramp"): its leg
    // tracks the velocity, so a drive at its force limit falls behind in velocity and catches
    // up, it winds up no position error. A holding brake holds a position; a slipping one is
    // friction: it stops the leg (zero velocity, no position) with up to its holding force.
    if (followsRamp(u))
      a_des(i) = a_r - 2.0 * k * (d.Ldot(i) - v_r);
    else if (brake_[u].slipping)
      a_des(i) = -2.0 * k * d.Ldot(i);
    else
      a_des(i) = -2.0 * k * d.Ldot(i) - k * k * (d.kin.L(i) - L_r);
  }
  if (saturated) saturated->fill(false);
  Vec6 lambda = Vec6::Zero();
  if (std::none_of(on.begin(), on.end(), [](bool x) { return x; })) return lambda;
  const model::Mat6 Ainv = d.A.ldlt().solve(model::Mat6::Identity());
  const Vec6 free_acc = Ainv * (f + d.H_lu.solve(w) - d.B);
  Vec6 clamped = Vec6::Zero();  // forces of the legs at their limit
  for (int pass = 0; pass < 6; ++pass) {
    model::Mat6 M = Ainv;
    Vec6 rhs = Vec6::Zero();
    const Vec6 acc = free_acc + Ainv * clamped;
    for (int i = 0; i < 6; ++i) {
      if (on[static_cast<std::size_t>(i)]) {
        rhs(i) = a_des(i) - acc(i);
      } else {
        M.row(i).setZero();
        M.col(i).setZero();
        M(i, i) = 1.0;
      }
    }
    const Vec6 x = M.ldlt().solve(rhs);
    bool again = false;
    for (int i = 0; i < 6; ++i) {
      const auto u = static_cast<std::size_t>(i);
      if (on[u] && std::abs(x(i)) > limit(i)) {
        on[u] = false;
        clamped(i) = x(i) > 0.0 ? limit(i) : -limit(i);
        if (saturated) (*saturated)[u] = true;
        again = true;
      }
    }
    if (!again) {
      for (int i = 0; i < 6; ++i) lambda(i) = on[static_cast<std::size_t>(i)] ? x(i) : clamped(i);
      return lambda;
    }
  }
  return clamped;
}

void Plant::switchBrakes() {
  const config::PlantConfig& pc = rig_.plant;
  if (!(pc.brake_holding_force_N > 0.0)) return;  // a rig without brakes
  for (std::size_t i = 0; i < 6; ++i) {
    Brake& b = brake_[i];
    // Closed while the power stage is off, and once a stop's ramp has ended and the leg is at
    // standstill: moving less than one encoder count per communication period (the drive holds
    // the leg until its brake reports closed, drive.hpp DriveSettings).
    const int ii = static_cast<int>(i);
    const double still_m_per_s = standstillSpeed(i);
    const bool want =
        cmd_[i].mode == drive::ForceCommand::Mode::kOff ||
        (cmd_[i].mode == drive::ForceCommand::Mode::kStop && t_s_ + 1e-12 >= stop_[i].rampEnd() &&
         std::abs(d_.Ldot(ii)) <= still_m_per_s);
    if (want != b.commanded) {
      b.commanded = want;
      b.switch_at_s = t_s_ + (want ? pc.brake_close_delay_s : pc.brake_release_delay_s);
    }
    if (b.commanded != b.closed && t_s_ + 1e-12 >= b.switch_at_s) {
      b.closed = b.commanded;
      b.slipping = false;
      b.force_N = 0.0;
      if (b.closed) {
        b.lock_m = d_.kin.L(ii);
        stop_[i].f0_N = f_act_(ii);  // what the drive holds on the closed brake until it is off
        ++stats_.brake_closings;
        // A friction brake that closes on a moving leg (the power stage went off first, or the
        // drive gave up waiting for standstill) does not lock it where it is: it slips, stopping
        // the leg with up to its holding force, and holds where the leg came to a standstill.
        const double v = d_.Ldot(ii);
        stats_.brake_close_speed_max_m_per_s =
            std::max(stats_.brake_close_speed_max_m_per_s, std::abs(v));
        if (std::abs(v) > still_m_per_s) {
          b.slipping = true;
          b.slip_start_m = b.lock_m;
          ++stats_.brake_slips;
        }
      }
      drives_[i].setBrakeClosed(b.closed);
    }
  }
}

void Plant::afterSubstep() {
  // The constraint forces at the new state: the actuators' forces on their ramps, the brakes'.
  std::array<bool, 6> saturated{};
  const Vec6 f = legForces(d_, t_s_);
  const Vec6 lambda = constraintForces(d_, t_s_, t_s_, f, wrench_ + padWrench(d_), &saturated);
  for (std::size_t i = 0; i < 6; ++i) {
    Brake& b = brake_[i];
    const int ii = static_cast<int>(i);
    if (followsRamp(i)) {
      f_act_(ii) = lambda(ii);
      if (saturated[i]) ++stats_.stop_saturations;
    }
    if (cmd_[i].mode == drive::ForceCommand::Mode::kStop) {
      stats_.stop_excursion_max_m =
          std::max(stats_.stop_excursion_max_m, std::abs(d_.kin.L(ii) - stop_[i].L0_m));
    }
    if (!b.closed) continue;
    b.force_N = lambda(ii);
    if (b.slipping) {
      stats_.brake_slip_max_m =
          std::max(stats_.brake_slip_max_m, std::abs(d_.kin.L(ii) - b.slip_start_m));
      // Stopped on the brake (within its force, down to the drive's standstill): it holds
      // there. The lock then starts from under one count per period, so the position
      // constraint's transient stays far below a count (drift <= v 2 h / e, critical damping).
      if (!saturated[i] && std::abs(d_.Ldot(ii)) <= standstillSpeed(i)) {
        b.slipping = false;
        b.lock_m = d_.kin.L(ii);
      }
      continue;
    }
    // It ran out of force in this substep, at its end or at one of RK4's stages within it (a
    // load that peaks inside a substep, e.g. while the other legs' ramps saturate): its motion
    // is the slip's, not the hold's.
    if (saturated[i] || stage_saturated_[i]) {
      b.slipping = true;
      b.slip_start_m = b.lock_m;
      ++stats_.brake_slips;
      stats_.brake_slip_max_m =
          std::max(stats_.brake_slip_max_m, std::abs(d_.kin.L(ii) - b.slip_start_m));
      continue;
    }
    stats_.brake_hold_drift_max_m =
        std::max(stats_.brake_hold_drift_max_m, std::abs(d_.kin.L(ii) - b.lock_m));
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

double Plant::stepSize() const {
  const config::PlantConfig& pc = rig_.plant;
  if (pc.contact_substep_s >= pc.substep_s) return pc.substep_s;
  const bool constrained =
      std::any_of(brake_.begin(), brake_.end(), [](const Brake& b) { return b.closed; }) ||
      std::any_of(cmd_.begin(), cmd_.end(), [](const drive::ForceCommand& c) {
        return c.mode == drive::ForceCommand::Mode::kStop;
      });
  if (constrained) return pc.contact_substep_s;
  // Within reach of an end stop or a rest pad: closer than what the present speed covers in two
  // smooth substeps, plus 1 mm for what the forces can add to it in that time (1 mm in 1 ms is
  // 2000 m/s^2, twice what the drives' 1500 N give a 1 kg leg).
  const double h2 = 2.0 * pc.substep_s;
  for (int i = 0; i < 6; ++i) {
    const double lo = rig_.legs.zero_length_m(i), hi = lo + rig_.legs.stroke_m(i);
    const double reach = 1e-3 + h2 * std::abs(d_.Ldot(i));
    if (d_.kin.L(i) - lo < reach || hi - d_.kin.L(i) < reach) return pc.contact_substep_s;
    const model::Vec3 vA =
        x_.twist.head<3>() + x_.twist.tail<3>().cross(d_.kin.Ra[static_cast<std::size_t>(i)]);
    const double z = models_[model_].params().b[static_cast<std::size_t>(i)](2) +
                     d_.kin.l[static_cast<std::size_t>(i)](2);
    if (z - pc.rest_pad_z_m < 1e-3 + h2 * std::abs(vA(2))) return pc.contact_substep_s;
  }
  return pc.substep_s;
}

double Plant::nextRampEnd() const {
  double t = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < 6; ++i) {
    if (followsRamp(i) && stop_[i].rampEnd() > t_s_ + 1e-12) t = std::min(t, stop_[i].rampEnd());
  }
  return t;
}

void Plant::advanceTo(double t_end_s) {
  while (t_end_s - t_s_ > 1e-12) {
    // A ramp's end ends a substep: its deceleration steps to zero there, and RK4's stages
    // sampled across that step would integrate a deceleration the leg never had (h/6 of it from
    // the first stage alone: 20 m/s^2 for a ramp of 0.1 us in a 0.1 ms substep gave a leg at
    // rest 0.33 mm/s, which the velocity constraint then took a millisecond to remove).
    const double left = std::min(t_end_s, nextRampEnd()) - t_s_;
    const int n = std::max(1, static_cast<int>(std::ceil(left / stepSize() - 1e-9)));
    substep(left / n);
  }
}

void Plant::substep(double h) {
  applyEvents(t_s_, now_ns_);
  h_s_ = h;
  switchBrakes();
  const bool constrained =
      std::any_of(brake_.begin(), brake_.end(), [](const Brake& b) { return b.closed; }) ||
      std::any_of(cmd_.begin(), cmd_.end(), [](const drive::ForceCommand& c) {
        return c.mode == drive::ForceCommand::Mode::kStop;
      });
  const double tau = rig_.plant.actuator_time_constant_s;
  for (std::size_t i = 0; i < 6; ++i) {
    if (cmd_[i].mode == drive::ForceCommand::Mode::kOff)
      f_act_(static_cast<int>(i)) = 0.0;
    else if (cmd_[i].mode == drive::ForceCommand::Mode::kTarget && tau == 0.0)
      f_act_(static_cast<int>(i)) = cmd_[i].target_N;
  }
  substep_t0_s_ = t_s_;
  f_substep0_ = f_act_;
  stage_saturated_.fill(false);
  const model::Model& m = models_[model_];
  // The constraints need the joint-space terms; free motion only J and eta. d_ holds the last
  // substep's final evaluation, the first stage of this one, unless the model changed (a
  // payload event) or more terms are needed now.
  const auto parts = constrained ? model::DynamicsParts::kAll : model::DynamicsParts::kTaskSpace;
  if (d_model_ != model_ || (parts == model::DynamicsParts::kAll && d_.parts != parts)) {
    model::computeDynamics(m, x_.pose, x_.twist, d_, parts);
    d_model_ = model_;
  }
  // The wrench law runs after the force law at each stage, on the same evaluated dynamics d_.
  x_ = model::rk4StepContinuing(
      m, x_, t_s_, h,
      [&](double t, const model::DynamicsData& dd) {
        Vec6 f = legForces(dd, t);
        if (constrained) {
          std::array<bool, 6> sat{};
          f += constraintForces(dd, t, substep_t0_s_, f, wrench_ + padWrench(dd), &sat);
          for (std::size_t i = 0; i < 6; ++i) stage_saturated_[i] = stage_saturated_[i] || sat[i];
        }
        return f;
      },
      [&](double) { return (wrench_ + padWrench(d_)).eval(); }, parts, d_);
  t_s_ += h;
  ++stats_.substeps;
  for (std::size_t i = 0; i < 6; ++i) {
    const int ii = static_cast<int>(i);
    if (cmd_[i].mode == drive::ForceCommand::Mode::kTarget && tau > 0.0)
      f_act_(ii) = cmd_[i].target_N + (f_act_(ii) - cmd_[i].target_N) * std::exp(-h / tau);
  }
  if (constrained) afterSubstep();
  if (!x_.pose.allFinite() || !x_.twist.allFinite())
    throw std::runtime_error(
        "the plant's state is no longer finite at t = " + std::to_string(t_s_) + " s (diverged)");
}

void Plant::coast(double dt_s) {
  if (!lockstep_) throw std::logic_error("Plant::coast is for a lockstep plant");
  if (released_ && dt_s > 0.0) advanceTo(t_s_ + dt_s);
}

void Plant::onSync(std::uint8_t counter, std::int64_t now_ns, std::int64_t arrival_ns) {
  ++stats_.syncs;
  sync_arrival_ns_ = arrival_ns;
  if (released_) {
    if (lockstep_) {
      const std::int64_t T_ns = drives_[0].cyclePeriodNs();
      for (const auto& d : drives_)
        if (d.cyclePeriodNs() != T_ns) {
          ++stats_.cycle_mismatch;
          break;
        }
      advanceTo(t_s_ + static_cast<double>(T_ns) * 1e-9);
    } else {
      // Whole substeps up to the SYNC's arrival on the bus, then the rest exactly: the
      // encoders sample the physics at this SYNC, as a drive latches them on its reception,
      // not when this process got to read the frame (in the TCG guest up to tens of ms later:
      // the platform's motion over that delay read as a measurement error, different in each
      // cycle), and the commands it releases start there. Physics already past the arrival
      // (the process integrated before it read the frame) samples where it is.
      // At most one pass of physics (passSubsteps): a plant that cannot reach the arrival
      // within it samples where its physics is, and says how far behind (Truth::lag_s).
      const double delay_s = static_cast<double>(now_ns - arrival_ns) * 1e-9;
      stats_.sync_read_delay_max_s = std::max(stats_.sync_read_delay_max_s, delay_s);
      stats_.sync_read_delay_sum_s += delay_s;
      const bool reached = pollRealtime(arrival_ns);
      const double arrival_s = static_cast<double>(arrival_ns - release_ns_) * 1e-9;
      if (reached) advanceTo(std::max(t_s_, arrival_s));
      sample_lag_s_ = std::max(0.0, arrival_s - t_s_);
      if (!reached) ++stats_.syncs_sampled_behind;
      stats_.sync_sample_lag_max_s = std::max(stats_.sync_sample_lag_max_s, sample_lag_s_);
      now_ns_ = now_ns;
    }
  }
  applyEvents(t_s_, now_ns);
  const double res = rig_.drive.encoder_resolution_m;
  for (std::size_t i = 0; i < 6; ++i) {
    const int ii = static_cast<int>(i);
    drive::Sample s;
    // A jump is in the drive's 0x6064 (its TPDO and its software position limits see it); the
    // quick stop's ramp, the drive's own loop in this model, follows the true length.
    s.position = (frozen_[i] ? frozen_count_[i]
                             : encoderCount(d_.kin.L(ii), rig_.legs.zero_length_m(ii), res)) +
                 jump_counts_[i];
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

bool Plant::integrateTo(std::int64_t now_ns, int& budget) {
  const double target = static_cast<double>(now_ns - release_ns_) * 1e-9;
  stats_.realtime_lag_max_s = std::max(stats_.realtime_lag_max_s, target - t_s_ - stepSize());
  for (;;) {
    // A ramp's end ends a substep here too (advanceTo says why). Without it a stop begun at
    // rest, its ramp a few µs long, had RK4 integrate 0x6085 for a whole 2 ms substep: the
    // legs' decelerations, each in the sign of its own tiny speed, asked more than 0x6072 of
    // the constraint, and the platform moved 0.35 mm where lockstep moved 0.45 µm (plant_test
    // ARealtimeQuickStopEndsItsRampsAtTheirEndsAsLockstepDoes).
    const double h = std::min(stepSize(), nextRampEnd() - t_s_);
    if (t_s_ + h > target + 1e-12) return true;
    if (budget <= 0) return false;
    substep(h);
    --budget;
  }
}

double Plant::periodS() const {
  // 0x1006 of drive 1 (the one lockstep counts), never shorter than one substep (0: not set).
  return std::max(static_cast<double>(drives_[0].cyclePeriodNs()) * 1e-9, rig_.plant.substep_s);
}

int Plant::passSubsteps() const {
  // One period of smooth substeps, plus one for each leg whose quick stop ramp ends inside a
  // substep and splits it (advanceTo): a plant that keeps up never runs out of it at a SYNC.
  return static_cast<int>(std::ceil(periodS() / rig_.plant.substep_s - 1e-9)) + 6;
}

double Plant::maxLagS() const {
  return std::max(1, rig_.plant.sync_timeout_periods) * periodS();
}

void Plant::judgeLag(std::int64_t now_ns, bool behind) {
  const auto max_lag_ns = static_cast<std::int64_t>(std::llround(maxLagS() * 1e9));
  if (!behind) {
    behind_ = false;
    // An overrun episode ends once the physics has kept up for the time it may lag.
    if (overrun_reported_ && now_ns - caught_up_since_ns_ > max_lag_ns) overrun_reported_ = false;
    return;
  }
  ++stats_.passes_behind;
  caught_up_since_ns_ = now_ns;
  const double lag_s = static_cast<double>(now_ns - release_ns_) * 1e-9 - t_s_;
  if (!behind_) {
    behind_ = true;
    behind_lag0_s_ = lag_s;
  }
  // Behind by what a freeze of the process left (it catches up) is not an overrun; falling a
  // further maxLagS() behind while integrating without pause is: the physics costs more than
  // the wall time it simulates. It drops its lag (from here it runs that much behind the wall
  // clock), and the drives say so once per episode.
  if (lag_s - behind_lag0_s_ <= maxLagS()) return;
  release_ns_ += static_cast<std::int64_t>(std::llround(lag_s * 1e9));
  ++stats_.realtime_slips;
  stats_.realtime_slipped_s += lag_s;
  behind_ = false;
  if (!overrun_reported_) {
    overrun_reported_ = true;
    ++stats_.overrun_episodes;
    for (auto& d : drives_) d.reportOverrun();
  }
}

bool Plant::pollRealtime(std::int64_t now_ns) {
  // A drive timer that expired while this process was away (the guest descheduled it) acts
  // at its own time, as in a drive that never stopped: the physics up to it, then the drive
  // (a SYNC watchdog's quick stop starts where it would have, not at the start of the gap
  // nor at its end). The substeps are the same as in one pass: whole ones up to each time.
  // What a drive sends on a schedule (heartbeats, event TPDOs) goes out once at `now_ns`,
  // not as a burst of what the gap missed. Bounded twice: a timer that does not move on after
  // its poll cannot hold the loop, and one call integrates at most passSubsteps(); a timer
  // the physics has not reached then waits for a later call.
  int budget = passSubsteps();
  bool reached = true;
  for (int k = 0; k < kMaxTimersPerPoll; ++k) {
    std::int64_t due = kNever;
    for (const auto& d : drives_) due = std::min(due, d.nextWatchdogDeadline());
    due = std::max(due, release_ns_ + static_cast<std::int64_t>(std::llround(t_s_ * 1e9)));
    if (due >= now_ns) break;
    if (!integrateTo(due, budget)) {
      reached = false;
      break;
    }
    now_ns_ = due;
    for (auto& d : drives_) d.pollWatchdogs(due);
    takeCommands();
    ++stats_.timers_caught_up;
  }
  now_ns_ = now_ns;
  for (auto& d : drives_) {
    if (reached)
      d.poll(now_ns);
    else
      d.pollSends(now_ns);
  }
  takeCommands();
  if (reached) reached = integrateTo(now_ns, budget);
  judgeLag(now_ns, !reached);
  return reached;
}

void Plant::poll(std::int64_t now_ns) {
  if (released_ && !lockstep_) {
    pollRealtime(now_ns);
    return;
  }
  now_ns_ = now_ns;
  for (auto& d : drives_) d.poll(now_ns);
  takeCommands();
}

std::int64_t Plant::nextDeadline() const {
  std::int64_t t = kNever;
  for (const auto& d : drives_) t = std::min(t, d.nextDeadline());
  if (released_ && !lockstep_)
    t = std::min(t,
                 release_ns_ + static_cast<std::int64_t>(std::llround((t_s_ + stepSize()) * 1e9)));
  return t;
}

Truth Plant::truth() {
  Truth o;
  o.t_s = t_s_;
  o.sync_arrival_ns = sync_arrival_ns_;
  o.lag_s = sample_lag_s_;
  o.slipped_s = stats_.realtime_slipped_s;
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
    o.brake[i] = !b.closed    ? BrakeState::kOpen
                 : b.slipping ? BrakeState::kSlipping
                              : BrakeState::kHolding;
    o.brake_force_N(static_cast<int>(i)) = b.closed ? b.force_N : 0.0;
  }
  return o;
}

}  // namespace stewart::plant
