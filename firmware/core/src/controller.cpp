// The controller's cycle (controller.hpp; docs/controller.md).
#include "stewart/controller/controller.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "stewart/can/busload.hpp"
#include "stewart/can/cia402.hpp"
#include "stewart/control/gains.hpp"
#include "stewart/model/dynamics.hpp"

namespace stewart::controller {
namespace {

namespace cw = can::cia402::controlword;
using can::cia402::State;

std::int32_t counts(double L_m, double zero_m, double res_m) {
  return static_cast<std::int32_t>(std::llround((L_m - zero_m) / res_m));
}

}  // namespace

const char* toString(RunState s) {
  switch (s) {
    case RunState::kBooting: return "booting";
    case RunState::kEnabling: return "enabling";
    case RunState::kRunning: return "running";
    case RunState::kReacting: return "reacting";
    case RunState::kStopping: return "stopping";
    case RunState::kStopped: return "stopped";
    case RunState::kFailed: return "failed";
  }
  return "?";
}

control::TrajectoryLimits trajectoryLimitsFor(const config::RigConfig& rig, const Settings& s) {
  control::TrajectoryLimits lim;
  lim.min_length_m = rig.legs.min_length_m;
  lim.max_length_m = rig.legs.max_length_m;
  lim.max_cond_H = rig.control.max_cond_H;
  lim.max_force_N = s.ctc.max_force_N;
  lim.max_speed_m_per_s = rig.drive.max_speed_m_per_s;
  return lim;
}

can::BusLoadInput busLoadInputFor(const config::RigConfig& rig) {
  can::BusLoadInput in;
  in.rate_hz = rig.control.rate_hz;
  in.fd = rig.bus.kind == config::BusKind::kFd;
  in.nominal_bps = rig.bus.nominal_bitrate_bps;
  in.data_bps = rig.bus.data_bitrate_bps;
  in.heartbeat_period_s =
      std::min(rig.controller.master_heartbeat_ms, rig.controller.drive_heartbeat_ms) / 1000.0;
  return in;
}

Settings settingsFor(const config::RigConfig& rig) {
  Settings s;
  const double T = 1.0 / rig.control.rate_hz;
  s.period_ns = std::llround(T * 1e9);
  const config::ControllerConfig& c = rig.controller;
  master::MasterConfig& m = s.master;
  m.period_us = static_cast<std::uint32_t>(std::llround(T * 1e6));
  m.master_heartbeat_ms = static_cast<std::uint16_t>(c.master_heartbeat_ms);
  m.drive_heartbeat_ms = static_cast<std::uint16_t>(c.drive_heartbeat_ms);
  m.consumer_time_ms = static_cast<std::uint16_t>(c.drive_consumer_time_ms);
  m.drive_heartbeat_timeout_ms = static_cast<std::uint16_t>(c.drive_heartbeat_timeout_ms);
  m.rated_force_mN = static_cast<std::uint32_t>(std::llround(rig.drive.rated_force_N * 1000.0));
  m.max_force_per_mille = rig.drive.max_force_per_mille;
  m.boot_timeout_ns = std::llround(c.boot_timeout_s * 1e9);
  m.sdo_timeout_ns = std::llround(c.sdo_timeout_s * 1e9);
  const double res = rig.drive.encoder_resolution_m;
  m.quick_stop_deceleration =
      static_cast<std::uint32_t>(std::llround(rig.drive.quick_stop_deceleration_m_per_s2 / res));
  for (std::size_t i = 0; i < master::kDrives; ++i) {
    const int k = static_cast<int>(i);
    // The drives' limits, wider than the supervisor's by the margin: a stop that overshoots a
    // stroke limit by less leaves a drive that can be enabled again for the way back.
    const double margin = rig.legs.drive_limit_margin_m;
    m.limit_min[i] = counts(rig.legs.min_length_m(k) - margin, rig.legs.zero_length_m(k), res);
    m.limit_max[i] = counts(rig.legs.max_length_m(k) + margin, rig.legs.zero_length_m(k), res);
  }

  control::CtcConfig& cc = s.ctc;
  cc.period_s = T;
  cc.max_force_N = rig.drive.maxForceN();
  cc.observer_omega_rad_s = rig.control.observer_omega_rad_s;
  cc.max_force_rate_N_per_s = rig.control.max_force_rate_N_per_s;
  cc.actuator_time_constant_s = rig.drive.force_time_constant_s;
  cc.fk.tolerance_m = rig.control.fk_tolerance_m;
  cc.disturbance_omega_rad_s = rig.control.disturbance_observer_omega_rad_s;
  if (rig.control.outer_loop == config::OuterLoop::kPd) {
    cc.gains = control::pdGains(rig.control.pd.omega_r_rad_s, rig.control.pd.xi);
  } else {
    const auto g = control::lqrGains(rig.control.lqr.q_position, rig.control.lqr.q_velocity,
                                     rig.control.lqr.r);
    if (!g) {
      throw config::ConfigError(rig.file.string(), 0, "control.lqr", "",
                                "the LQR design has no stabilizing solution");
    }
    cc.gains = *g;
  }

  const config::SupervisorSettings& sv = rig.supervisor;
  control::SupervisorConfig& sc = s.supervisor;
  const int cycles[control::fault::kKinds] = {
      sv.missing_tpdo_cycles,     sv.implausible_position_cycles,
      sv.stale_position_cycles,   sv.fk_failure_cycles,
      sv.heartbeat_lost_cycles,   sv.emcy_cycles,
      sv.stroke_limit_cycles,     sv.force_limit_cycles,
      sv.drive_nmt_cycles,        sv.foreign_sync_cycles,
      sv.conflicting_tpdo_cycles, sv.drive_disabled_cycles,
      sv.bus_down_cycles,         sv.tx_refused_cycles};
  std::copy(std::begin(cycles), std::end(cycles), std::begin(sc.cycles));
  sc.max_prediction_error_m = sv.max_prediction_error_m;
  sc.stale_motion_m = sv.stale_motion_m;
  sc.stale_reference_motion_m = sv.stale_reference_motion_m;
  sc.reaction = sv.safe_hold ? control::Reaction::kSafeHold : control::Reaction::kQuickStop;
  sc.record_cycles = sv.record_cycles;

  s.legs = rig.legs;
  s.encoder_resolution_m = res;
  s.rated_force_N = rig.drive.rated_force_N;
  s.max_force_per_mille =
      static_cast<std::int16_t>(std::min<int>(rig.drive.max_force_per_mille, 32767));
  s.error_feedback_quantiser = rig.control.error_feedback_quantiser;
  s.home = rig.nominal.home;
  s.stop_slowdown_s = c.stop_slowdown_s;
  s.return_speed_m_per_s = c.return_speed_m_per_s;
  // The TPDO deadline from the bus budget: SYNC and the six TPDO1 at their worst-case frame
  // times (spec.md "Bus budget", classic or FD), serialized, plus the drive's response.
  const can::BusLoad bl = can::busLoad(busLoadInputFor(rig));
  s.tpdo_deadline_ns = std::llround((bl.sync_s + 6.0 * bl.tpdo1_s + c.drive_response_s) * 1e9);
  s.enable_timeout_cycles = std::max(1, static_cast<int>(std::lround(c.enable_timeout_s / T)));
  s.stop_timeout_cycles = std::max(1, static_cast<int>(std::lround(c.stop_timeout_s / T)));
  return s;
}

Controller::Controller(const model::Model& nominal, const Settings& settings,
                       const control::Trajectory& trajectory, can::Transport& tx)
    : model_(nominal),
      s_(settings),
      hold_(settings.home),
      active_(&trajectory),
      master_(settings.master, tx),
      intake_(settings.master.period_us,
              settings.supervisor.cycles[control::kindIndex(control::fault::kMissingTpdo)],
              settings.encoder_resolution_m, settings.legs),
      ctc_(nominal, settings.ctc),
      supervisor_(settings.supervisor, settings.legs.min_length_m, settings.legs.max_length_m) {
  model::DynamicsData d;
  f_hold_ = model::staticForces(model_, s_.home, d);
  f_last_ = f_hold_;
}

void Controller::startBoot(std::int64_t now_ns) {
  state_ = RunState::kBooting;
  master_.startBoot(now_ns);
}

void Controller::onFrame(const can::Frame& f, std::int64_t now_ns) {
  if (const auto tpdo = master_.onFrame(f, now_ns)) intake_.onTpdo1(*tpdo, now_ns);
}

void Controller::onBusState(can::BusState s) {
  using can::BusState;
  if (s == bus_state_) return;
  if (s == BusState::kWarning) ++bus_counters_.warnings;
  if (s == BusState::kPassive) ++bus_counters_.passives;
  if (s == BusState::kBusOff) ++bus_counters_.bus_offs;
  if (s == BusState::kActive && bus_state_ == BusState::kBusOff) ++bus_counters_.restarts;
  bus_state_ = s;
}

void Controller::poll(std::int64_t now_ns) {
  master_.poll(now_ns);
  if (state_ == RunState::kBooting) {
    if (master_.phase() == master::Phase::kFailed) {
      std::snprintf(error_, sizeof error_, "boot failed: %s", master_.error());
      state_ = RunState::kFailed;
    } else if (master_.phase() == master::Phase::kStarted) {
      state_ = RunState::kEnabling;
      phase_cycles_ = 0;
    }
  }
}

bool Controller::cyclic() const {
  return master_.phase() == master::Phase::kStarted && !finished();
}

void Controller::beginCycle(std::int64_t now_ns, std::int64_t grid_index) {
  master_.sendSync();
  intake_.onSync();
  // A skipped period (an overrun) invalidates the one-period prediction: the platform moved for
  // more than T since the last SYNC, so plausibility cannot be judged against it this cycle.
  // The law still needs a length for a leg whose TPDO is missing: the estimate carried over the
  // skipped periods under the force the drives kept applying (CtcController::coast), not the
  // last length received, which is that many periods old while the other legs' are new. Fed
  // such a mix after a stall (`stewart-sil --stall`, docs/control.md "Stalls"), the law
  // commanded the force limit.
  const std::int64_t skipped = grid_index - grid_index_ - 1;
  const bool law = state_ == RunState::kRunning || (state_ == RunState::kStopping && slowing_);
  prediction_coasted_ = false;
  if (skipped != 0) {
    if (skipped > 0 && prediction_valid_ && law) {
      L_pred_ = ctc_.coast(static_cast<int>(skipped));
      prediction_coasted_ = true;
    }
    prediction_valid_ = false;
  }
  grid_index_ = grid_index;
  // A node that missed the last cycle may answer that SYNC after this one (a TPDO carries no
  // SYNC counter): the intake tells that late answer from this cycle's by its position, against
  // the estimate the law ran on and the prediction for this SYNC. A node it cannot judge runs
  // every leg on the estimate (running()).
  unjudged_ = intake_.expectLateAnswers(law && (prediction_valid_ || prediction_coasted_), L_pred_);
  record_.cycle = static_cast<std::int64_t>(master_.counters().syncs);
  record_.sync_ns = now_ns;
  record_.sync_counter = master_.syncCounter();
}

void Controller::measure() {
  CycleRecord& r = record_;
  r.tpdo_missing = 0;
  r.heartbeat_lost = 0;
  r.nmt_lost = 0;
  r.tpdo_conflict = 0;
  const master::MasterCounters& mc = master_.counters();
  r.foreign_syncs = static_cast<std::uint8_t>(
      std::min<std::uint64_t>(mc.foreign_syncs - foreign_syncs_seen_, 255));
  foreign_syncs_seen_ = mc.foreign_syncs;
  const TpdoCounters& tc = intake_.counters();
  r.bus_anomalies = {tc.duplicates, tc.conflicts, mc.foreign_syncs, mc.malformed_frames,
                     mc.unexpected_nmt};
  r.tpdo_last_after_sync_ns = -1;
  // The bus: a send or receive that met ENETDOWN since the last cycle, or bus-off; frames the
  // TX queue refused (the RPDOs of the last cycle, the SYNC of this one).
  const bool net_down = net_down_seen_ || mc.tx_net_down != tx_net_down_seen_;
  if (net_down) ++bus_counters_.net_downs;
  r.bus_down = net_down || bus_state_ == can::BusState::kBusOff;
  r.tx_refused = mc.tx_refused != tx_refused_seen_;
  net_down_seen_ = false;
  tx_net_down_seen_ = mc.tx_net_down;
  tx_refused_seen_ = mc.tx_refused;
  // The law commands enable operation in these states: a drive found in another state left it
  // on its own (the reaction and the stop command quick stop, the enable sequence steps).
  const bool commanded_enabled =
      state_ == RunState::kRunning || (state_ == RunState::kStopping && slowing_);
  r.drive_disabled = 0;
  std::uint8_t emcy = 0;
  for (int n = 1; n <= master::kDrives; ++n) {
    const auto i = static_cast<std::size_t>(n - 1);
    const master::DriveView& d = master_.drive(n);
    const TpdoNode& t = intake_.node(n);
    const auto bit = static_cast<std::uint8_t>(1u << (n - 1));
    if (t.in) {
      r.L_m(n - 1) = intake_.lengthM(n);
      r.statusword[i] = t.statusword;
      r.tpdo_last_after_sync_ns = std::max(r.tpdo_last_after_sync_ns, t.arrival_ns - r.sync_ns);
    } else {
      r.tpdo_missing |= bit;
      // Within the supervisor's tolerance the law runs on the one-cycle prediction (or, after
      // skipped periods, the estimate carried over them).
      if (prediction_valid_ || prediction_coasted_) r.L_m(n - 1) = L_pred_(n - 1);
    }
    if (d.heartbeat_lost) r.heartbeat_lost |= bit;
    if (d.nmt_lost) r.nmt_lost |= bit;
    if (commanded_enabled && t.in && can::cia402::stateOf(t.statusword) != State::kOperationEnabled)
      r.drive_disabled |= bit;
    if (d.emcys != emcys_seen_[i]) {
      emcys_seen_[i] = d.emcys;
      if (d.last_emcy != 0) emcy |= bit;
    }
  }
  emcy_ = emcy;
  // More TPDO1s than SYNCs, after crediting recent misses: a second producer.
  if (cyclic()) r.tpdo_conflict = intake_.closeCycle();
}

control::SupervisorInput Controller::supervisorInput() const {
  control::SupervisorInput in;
  in.tpdo_missing = record_.tpdo_missing;
  in.heartbeat_lost = record_.heartbeat_lost;
  in.emcy = emcy_;
  in.nmt_lost = record_.nmt_lost;
  in.tpdo_conflict = record_.tpdo_conflict;
  in.foreign_sync = record_.foreign_syncs != 0;
  in.drive_disabled = record_.drive_disabled;
  in.bus_down = record_.bus_down;
  in.tx_refused = record_.tx_refused;
  in.L_m = record_.L_m;
  return in;
}

bool Controller::allInState(int state) const {
  for (std::uint16_t sw : record_.statusword)
    if (can::cia402::stateOf(sw) != static_cast<State>(state)) return false;
  return true;
}

void Controller::enabling(std::array<std::uint16_t, 6>& cwd, Vec6& f) {
  for (std::size_t i = 0; i < 6; ++i) cwd[i] = master::enableStep(record_.statusword[i]);
  f = f_last_;
  if (record_.tpdo_missing == 0 && allInState(static_cast<int>(State::kOperationEnabled))) {
    // Every drive applies the force in flight from this SYNC on: the law takes over.
    state_ = RunState::kRunning;
    traj_origin_grid_ = grid_index_;
    if (run_start_cycle_ < 0) {
      run_start_grid_ = grid_index_;
      run_start_cycle_ = record_.cycle;
    }
    if (!ctc_started_) {
      ctc_.start(record_.L_m, s_.home, f_last_);
      ctc_started_ = true;
    } else {
      ctc_.start(record_.L_m, record_.pose, f_last_);
    }
    prediction_valid_ = false;
    running(cwd, f);
    return;
  }
  if (++phase_cycles_ > s_.enable_timeout_cycles) {
    int at = std::snprintf(error_, sizeof error_,
                           "enable sequence not done within %d cycles:", s_.enable_timeout_cycles);
    for (int n = 1; n <= 6 && at < static_cast<int>(sizeof error_); ++n)
      at += std::snprintf(
          error_ + at, sizeof error_ - static_cast<std::size_t>(at), " node %d %s (0x%04X)%s", n,
          can::cia402::toString(
              can::cia402::stateOf(record_.statusword[static_cast<std::size_t>(n - 1)])),
          record_.statusword[static_cast<std::size_t>(n - 1)],
          (record_.tpdo_missing >> (n - 1)) & 1 ? " no TPDO" : "");
    state_ = RunState::kFailed;
    // The drives that did enable must not stay enabled without a law: quick stop, no force.
    cwd.fill(can::cia402::controlword::kQuickStop);
    f.setZero();
  }
}

void Controller::running(std::array<std::uint16_t, 6>& cwd, Vec6& f) {
  CycleRecord& r = record_;
  const double t_traj = static_cast<double>(grid_index_ - traj_origin_grid_) * s_.ctc.period_s;
  // The supervisor's tests of this cycle's lengths, before the law uses them (the same input
  // its step below gets, but for the law's results).
  control::SupervisorInput in = supervisorInput();
  in.L_predicted_m = L_pred_;
  in.prediction_valid = prediction_valid_;
  in.L_reference_m = L_ref_sync_;
  const control::MeasurementDoubt doubt = supervisor_.doubt(in);
  // The law takes each length at most max_prediction_error_m from the one-cycle prediction
  // (the supervisor's implausibility bound), so that the observer learns no more than that from
  // a length that is wrong; in a cycle with an implausible length the law's force is not sent
  // either: the command in flight goes on (CtcController::holdForce). Fed the raw value, one
  // corrupted 6.6 mm jump made the law command the force limit and the platform moved by
  // centimetres before the second implausible cycle latched; with the clamp alone still one
  // force-limited period (16 mm in the stop at 50 Hz, 0.12 mm at 500 Hz: `stewart-sil
  // --scenario` with an encoder_jump, docs/control.md "Doubted lengths"). Taking the prediction
  // instead of the clamp was worse for a true return after a stale TPDO (1.04 mm from a
  // prediction made from stale data): the prediction, never corrected, stayed off and the
  // supervisor reacted to a fault within its tolerance.
  Vec6 L_law = r.L_m;
  if (prediction_valid_) {
    const double e = s_.supervisor.max_prediction_error_m;
    L_law = L_pred_ + (r.L_m - L_pred_).cwiseMax(-e).cwiseMin(e);
  }
  // A leg without a length the law can take: its TPDO missing, or its count standing still while
  // its reference moved by more than stale_reference_motion_m since the last SYNC (until the
  // count moves again or the stale check reacts, from its first frozen cycle on; fed the frozen
  // count, the law saw the leg fall behind by one period's motion more each cycle and pushed it:
  // node 2 frozen at speed moved the platform 0.99 mm in the stop without the disturbance
  // observer and 1.75 mm with it, on its prediction 0.16 and 0.22 mm, docs/control.md
  // "Disturbance observer"). Then every leg runs on the estimate (the one-cycle prediction, or
  // after skipped periods the estimate carried over them), the measured ones too: one
  // consistent state of the platform, not a mix of new and predicted lengths, whose forward
  // kinematics is a pose the platform never had. Fed the mix, two such cycles in a row after a
  // stall gave a force-limited command (the realtime soak met a chain of them and ended in a
  // stop of 14 cm; `stewart-sil --stall`, docs/control.md "Stalls"). The measured lengths still
  // go to the supervisor.
  if ((r.tpdo_missing != 0 || unjudged_ != 0 || doubt.frozen_under_reference != 0) &&
      (prediction_valid_ || prediction_coasted_))
    L_law = L_pred_;
  // What the next cycle needs to judge a late TPDO1 of a leg missing now (beginCycle).
  if (prediction_valid_ || prediction_coasted_)
    intake_.lawRan(L_law, r.L_m, L_pred_, r.tpdo_missing);
  // A cycle the supervisor doubted (any fault present, within its tolerance or not, a length
  // doubted now, a TPDO missing now) teaches the disturbance observer nothing: from a frozen
  // count it learned a disturbance that stopped the leg, and the law, asked for w - d, pushed
  // against it (docs/control.md "Disturbance observer"). It does not wind up at the force limit
  // either. (So a leg run on its prediction is run the same whether its count froze or its TPDO
  // was lost.)
  ctc_.holdDisturbance(supervisor_.verdict().faults != 0 || doubt.any() || r.tpdo_missing != 0 ||
                       unjudged_ != 0);
  ctc_.holdForce(doubt.implausible != 0);
  const control::CtcOutput out = ctc_.step(L_law, t_traj, *active_);
  r.fk_iterations = out.fk_iterations;
  r.saturated = out.saturated;
  const bool ok = out.status == control::CtcStatus::kOk;
  if (ok) {
    r.L_ref_m = out.L_ref_m;
    r.L_pred_m = out.L_pred_m;
    r.Ldot_est_m_s = out.Ldot_est_m_s;
    r.pose = out.pose;
    r.pose_ref = out.pose_ref;
  }
  in.fk_ok = ok;
  in.force_saturated = ok && out.saturated;
  const control::SupervisorVerdict v = supervisor_.step(r.cycle, in);
  r.faults = v.faults;
  r.cause = v.cause;
  if (ok) {
    L_ref_last_ = L_ref_sync_;
    track_last_ = (L_ref_sync_ - L_law).cwiseAbs();
    v_last_ = out.Ldot_est_m_s.cwiseAbs().cwiseMax(
        ((out.L_ref_m - L_ref_sync_) / s_.ctc.period_s).cwiseAbs());
    ref_last_valid_ = true;
    L_pred_ = out.L_pred_m;
    prediction_valid_ = true;
    L_ref_sync_ = out.L_ref_m;
  } else {
    prediction_valid_ = false;
  }
  if (v.react) {
    using control::fault::kForceLimit;
    using control::fault::kStrokeLimit;
    const bool can_hold = s_.supervisor.reaction == control::Reaction::kSafeHold && ok &&
                          (v.cause == kForceLimit || v.cause == kStrokeLimit);
    if (can_hold && v.triggered_now) {
      // Safe hold: keep the drives enabled and hold the pose measured now.
      hold_ = control::HoldTrajectory(out.pose);
      active_ = &hold_;
      traj_origin_grid_ = grid_index_;
    }
    if (!can_hold) {
      state_ = RunState::kReacting;
      cwd.fill(cw::kQuickStop);
      f.setZero();
      return;
    }
  }
  cwd.fill(cw::kEnableOperation);
  f = ok ? out.force_N : f_last_;  // no command from a failed step: the last one stays
}

const CycleRecord& Controller::endCycle(std::int64_t now_ns) {
  (void)now_ns;
  CycleRecord& r = record_;
  measure();
  std::array<std::uint16_t, 6> cwd{};
  Vec6 f = Vec6::Zero();
  r.fk_iterations = 0;
  r.saturated = false;
  r.faults = 0;
  r.cause = supervisor_.verdict().cause;
  if (run_start_cycle_ >= 0)
    r.t_s = static_cast<double>(grid_index_ - run_start_grid_) * s_.ctc.period_s;
  switch (state_) {
    case RunState::kEnabling: enabling(cwd, f); break;
    case RunState::kRunning: running(cwd, f); break;
    case RunState::kReacting: {
      // The supervisor keeps watching (a fault reset needs a fault-free last cycle).
      cwd.fill(cw::kQuickStop);
      r.faults = supervisor_.step(r.cycle, supervisorInput()).faults;
      break;
    }
    case RunState::kStopping: {
      if (slowing_) {
        // The controlled slowdown: the law and the supervisor as in running, for the
        // reference's slowdown and the settling time of the outer loop after it. A reaction
        // there quick stops the drives (running() commanded it) and the stop goes on from
        // there, quick stopped: the stop was asked for once, and a rig left reacting would wait
        // for a fault reset nobody sends.
        running(cwd, f);
        if (state_ == RunState::kReacting) {
          state_ = RunState::kStopping;
          slowing_ = false;
          phase_cycles_ = 0;
          break;
        }
        if (--slowdown_cycles_ <= 0) {
          slowing_ = false;
          phase_cycles_ = 0;
        }
        break;
      }
      cwd.fill(cw::kQuickStop);
      const bool all_off =
          r.tpdo_missing == 0 &&
          std::all_of(r.statusword.begin(), r.statusword.end(), [](std::uint16_t sw) {
            const State st = can::cia402::stateOf(sw);
            return st == State::kSwitchOnDisabled || st == State::kFault ||
                   st == State::kNotReadyToSwitchOn;
          });
      if (all_off || ++phase_cycles_ > s_.stop_timeout_cycles) {
        if (!all_off)
          std::snprintf(error_, sizeof error_,
                        "safe stop: drives not disabled within %d cycles (NMT stop sent)",
                        s_.stop_timeout_cycles);
        master_.sendNmt(all_off ? can::NmtCommand::kEnterPreOperational : can::NmtCommand::kStop);
        state_ = RunState::kStopped;
        r.state = state_;
        return r;
      }
      break;
    }
    default: break;
  }
  r.state = state_;
  // Quantise to what the drive applies: per-mille of the rated force, limited by 0x6072. While
  // the law runs, with error feedback: the residual of each rounding is added to the next
  // command, so the applied force's running sum stays within half a quantum of the law's and
  // the rounding error is a first difference (shaped away from the low frequencies the
  // platform responds to; docs/control.md "Error budget").
  const bool law = state_ == RunState::kRunning || (state_ == RunState::kStopping && slowing_);
  if (!law || !s_.error_feedback_quantiser) quant_error_N_.setZero();
  for (int i = 0; i < 6; ++i) {
    const double want = f(i) + quant_error_N_(i);
    const double pm = std::clamp(std::round(want / s_.rated_force_N * 1000.0),
                                 -static_cast<double>(s_.max_force_per_mille),
                                 static_cast<double>(s_.max_force_per_mille));
    r.force_per_mille[static_cast<std::size_t>(i)] = static_cast<std::int16_t>(pm);
    r.force_N(i) = pm * s_.rated_force_N / 1000.0;
    // At 0x6072's limit the excess is not carried (it would wind up): at most half a quantum.
    const double half_quantum_N = 0.5 * s_.rated_force_N / 1000.0;
    if (law && s_.error_feedback_quantiser)
      quant_error_N_(i) = std::clamp(want - r.force_N(i), -half_quantum_N, half_quantum_N);
  }
  r.controlword = cwd;
  if (state_ == RunState::kRunning || state_ == RunState::kEnabling ||
      (state_ == RunState::kStopping && slowing_))
    f_last_ = r.force_N;
  // The prediction keeps the unquantised command (docs/controller.md): the error feedback
  // makes the applied force's mean the law's without the law answering its own rounding.
  master_.sendRpdos(r.controlword, r.force_per_mille);
  return r;
}

void Controller::requestStop() {
  if (finished() || state_ == RunState::kStopping) return;
  if (state_ == RunState::kBooting) {
    state_ = RunState::kStopped;
    return;
  }
  if (state_ == RunState::kRunning) {
    // A controlled stop (stop category 1): bring the reference to rest along its path under
    // the law, hold it, then quick stop drives that are at rest. Independent per-drive ramps
    // from speed would ask the platform for accelerations the legs cannot give (docs/plant.md).
    const double T = s_.ctc.period_s;
    const double t_traj = static_cast<double>(grid_index_ - traj_origin_grid_) * T;
    const double stop_s = std::max(T, s_.stop_slowdown_s);
    slowdown_ = control::SlowdownTrajectory(*active_, t_traj, stop_s);
    active_ = &slowdown_;
    traj_origin_grid_ = grid_index_;
    slowing_ = true;
    // Then the outer loop settles: the error the slowdown left decays as exp(-omega t),
    // omega = sqrt(K_P) (critically damped PD; the LQR's poles are close to it), to 2 % after
    // 4 / omega.
    const double settle_s = 4.0 / std::sqrt(std::max(s_.ctc.gains.kp, 1e-9));
    slowdown_cycles_ = static_cast<int>(std::ceil((stop_s + settle_s) / T));
  }
  state_ = RunState::kStopping;
  phase_cycles_ = 0;
}

bool Controller::resetFaults() {
  refusal_[0] = '\0';
  note_[0] = '\0';
  if (state_ != RunState::kReacting) {
    std::snprintf(refusal_, sizeof refusal_, "fault reset ignored: nothing latched (%s)",
                  toString(state_));
    return false;
  }
  if (record_.tpdo_missing != 0) {
    std::snprintf(refusal_, sizeof refusal_, "fault reset refused: TPDOs missing (0x%02X)",
                  record_.tpdo_missing);
    return false;
  }
  if (record_.nmt_lost != 0) {
    std::snprintf(refusal_, sizeof refusal_,
                  "fault reset refused: drive(s) 0x%02X left operational since the start (lost "
                  "their configuration): restart the rig",
                  record_.nmt_lost);
    return false;
  }
  // Re-enable (fault reset where needed) and hold the pose measured now (FK of the last
  // lengths; the platform may have settled on its rest pads during the quick stop, or tilted
  // far from the last pose FK found, which may be NaN after the fault: then from home).
  model::KinematicsData kin;
  const model::FkResult fk = model::forwardKinematicsWithFallback(
      model_, record_.L_m, record_.pose, model_.params().home, s_.ctc.fk, kin);
  if (!fk.converged()) {
    std::snprintf(refusal_, sizeof refusal_,
                  "fault reset refused: forward kinematics of the measured lengths failed from "
                  "the last pose and from home (%s, residual %.3g m)",
                  model::toString(fk.status), fk.residual_m);
    return false;
  }
  model::DynamicsData d;
  const Vec6 f_hold = model::staticForces(model_, fk.pose, d);
  int leg = 0;
  if (f_hold.cwiseAbs().maxCoeff(&leg) > s_.ctc.max_force_N) {
    std::snprintf(refusal_, sizeof refusal_,
                  "fault reset refused: holding the measured pose needs %.0f N on leg %d, above "
                  "the %.0f N limit",
                  f_hold(leg), leg + 1, s_.ctc.max_force_N);
    return false;
  }
  const bool beyond = supervisor_.verdict().faults == control::fault::kStrokeLimit;
  if (!beyond && supervisor_.verdict().faults != 0) {
    std::snprintf(refusal_, sizeof refusal_, "fault reset refused: a fault is still present (0x%X)",
                  supervisor_.verdict().faults);
    return false;
  }
  // A length the supervisor cannot judge while the rig stands (no prediction): each leg must be
  // where a stop from the last SYNC the law ran at can have taken it, as the stop's bound X is
  // derived (docs/fault-catalog.md): its reference there, off by the law's tracking error then
  // (the length the law took, within max_prediction_error_m of its prediction) and by the
  // one-cycle check's bound, plus the leg's speed v for the two periods until the quick stop
  // acts and its ramp v^2 / 2 0x6085. A jump still in the count (a corrupted 0x6064) is further
  // off: re-enabled on it, the law held a pose the platform did not have, and when the count
  // came back the stop from that fight moved the platform by 27 mm (docs/reliability.md "Fault
  // campaigns"). The bound is a stop's with every drive powered and the law on its reference:
  // not checked after a reaction to a drive that lost its power stage (its leg falls for the
  // brake's closing time), to a leg beyond its stroke limit (the way back's own checks), or to
  // the force limit (the law was not on its reference).
  namespace fb = control::fault;
  const std::uint16_t unbounded = fb::kDriveDisabled | fb::kStrokeLimit | fb::kForceLimit;
  if (ref_last_valid_ && (supervisor_.verdict().cause & unbounded) == 0) {
    const double T = s_.ctc.period_s;
    // 0x6085 as the master configures it [counts/s^2 -> m/s^2]
    const double decel_m_s2 =
        static_cast<double>(s_.master.quick_stop_deceleration) * s_.encoder_resolution_m;
    for (int i = 0; i < 6; ++i) {
      const double v = v_last_(i);
      const double reach = track_last_(i) + s_.supervisor.max_prediction_error_m + v * 2.0 * T +
                           v * v / (2.0 * decel_m_s2);
      const double off = record_.L_m(i) - L_ref_last_(i);
      if (std::abs(off) > reach) {
        std::snprintf(refusal_, sizeof refusal_,
                      "fault reset refused: leg %d measures %.4f m, %.2f mm from its reference "
                      "when the law last ran, beyond a stop's %.2f mm",
                      i + 1, record_.L_m(i), off * 1e3, reach * 1e3);
        return false;
      }
    }
  }
  // Every drive must have taken the quick stop the reaction sent at its first SYNC: one that
  // still reports operation enabled did not, or what it reports is not what it is (a TPDO1
  // held stale on the bus: its lengths are then stale too). Re-enabled with it, the enable
  // sequence skipped that drive, and when its true state came through the rig reacted again
  // (a campaign run, docs/reliability.md "Fault campaigns").
  for (int n = 1; n <= 6; ++n) {
    const std::uint16_t sw = record_.statusword[static_cast<std::size_t>(n - 1)];
    if (can::cia402::stateOf(sw) == can::cia402::State::kOperationEnabled) {
      std::snprintf(refusal_, sizeof refusal_,
                    "fault reset refused: drive %d still reports operation enabled (0x%04X), "
                    "not the quick stop sent to it",
                    n, sw);
      return false;
    }
  }
  if (beyond) {
    if (!beginReturn(fk.pose)) return false;
  } else {
    (void)supervisor_.reset();  // accepts: no fault is present (refused above otherwise)
    hold_ = control::HoldTrajectory(fk.pose);
    active_ = &hold_;
  }
  record_.pose = fk.pose;
  f_last_ = f_hold;
  state_ = RunState::kEnabling;
  phase_cycles_ = 0;
  return true;
}

bool Controller::beginReturn(const Vec6& pose) {
  const Vec6& L = record_.L_m;
  const config::LegConfig& legs = s_.legs;
  // The drives fault at once when enabled beyond their software limits (0x607D): from there
  // nothing under control brings a leg back, the brakes hold it.
  for (int i = 0; i < 6; ++i) {
    const double lo = legs.min_length_m(i) - legs.drive_limit_margin_m;
    const double hi = legs.max_length_m(i) + legs.drive_limit_margin_m;
    if (L(i) < lo || L(i) > hi) {
      std::snprintf(refusal_, sizeof refusal_,
                    "fault reset refused: leg %d at %.4f m is beyond the drives' limits [%.4f, "
                    "%.4f] m (0x607D): no way back under control, the brakes hold it",
                    i + 1, L(i), lo, hi);
      return false;
    }
  }
  // Home, on a quintic (StepTrajectory) whose duration gives the legs a peak speed of about
  // return_speed_m_per_s: 15/8 of the mean speed, the quintic's peak (for the largest leg
  // motion, of the straight line in leg space the small pose change is close to); at least 1 s.
  model::KinematicsData home;
  model::inverseKinematics(model_, s_.home, home);
  const double dL = (home.L - L).cwiseAbs().maxCoeff();
  const double move_s = std::max(1.0, 1.875 * dL / s_.return_speed_m_per_s);
  // The way there within the drives' limits and their force (statics: at these speeds the
  // accelerations are of order dL / move_s^2, a few mm/s^2), checked at 33 points.
  const control::StepTrajectory way(pose, s_.home - pose, 0.0, move_s);
  model::DynamicsData d;
  model::KinematicsData kin;
  for (int k = 0; k <= 32; ++k) {
    const Vec6 p = way.at(move_s * k / 32.0).pose;
    model::inverseKinematics(model_, p, kin);
    const Vec6 f = model::staticForces(model_, p, d);
    int leg = 0;
    const double fmax = f.cwiseAbs().maxCoeff(&leg);
    bool stroke_ok = true;
    for (int i = 0; i < 6; ++i)
      stroke_ok = stroke_ok && kin.L(i) >= legs.min_length_m(i) - legs.drive_limit_margin_m &&
                  kin.L(i) <= legs.max_length_m(i) + legs.drive_limit_margin_m;
    if (!stroke_ok || !(fmax <= s_.ctc.max_force_N)) {
      std::snprintf(refusal_, sizeof refusal_,
                    "fault reset refused: the way back home leaves the drives' %s %.0f%% of the "
                    "way (leg %d)",
                    stroke_ok ? "force limit" : "limits", 100.0 * k / 32.0, leg + 1);
      return false;
    }
  }
  // The supervisor: a leg outside may move inwards, by no more than the implausibility bound
  // outwards, for the enable sequence, the move and the loop's settling (4 / sqrt(K_P)).
  const double T = s_.ctc.period_s;
  const double settle_s = 4.0 / std::sqrt(std::max(s_.ctc.gains.kp, 1e-9));
  const int cycles =
      s_.enable_timeout_cycles + static_cast<int>(std::ceil((move_s + settle_s) / T));
  if (!supervisor_.resetForReturn(L, s_.supervisor.max_prediction_error_m, cycles)) {
    std::snprintf(refusal_, sizeof refusal_, "fault reset refused: a fault is still present (0x%X)",
                  supervisor_.verdict().faults);
    return false;
  }
  return_ = way;
  active_ = &return_;
  int leg = 0;
  const double off = std::max((legs.min_length_m - L).maxCoeff(&leg), 0.0);
  int leg_hi = 0;
  const double off_hi = std::max((L - legs.max_length_m).maxCoeff(&leg_hi), 0.0);
  if (off_hi > off) leg = leg_hi;
  std::snprintf(note_, sizeof note_,
                "fault reset: leg %d %.1f mm outside its stroke limit; the way back home over "
                "%.1f s",
                leg + 1, 1e3 * std::max(off, off_hi), move_s);
  return true;
}

}  // namespace stewart::controller
