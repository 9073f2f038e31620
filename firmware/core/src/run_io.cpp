// Trajectory by name and the per-cycle CSV (run_io.hpp).
#include "stewart/controller/run_io.hpp"

namespace stewart::controller {

std::unique_ptr<control::Trajectory> makeTrajectory(const std::string& name, const Vec6& home,
                                                    const TrajectoryOptions& o) {
  if (name == "hold") return std::make_unique<control::HoldTrajectory>(home);
  if (name == "circle")
    return std::make_unique<control::CircleTrajectory>(home, o.circle_radius_m, o.circle_period_s,
                                                       o.circle_ramp_s);
  if (name == "step") {
    Vec6 delta = Vec6::Zero();
    delta(2) = o.step_z_m;
    return std::make_unique<control::StepTrajectory>(home, delta, o.step_at_s, 0.0);
  }
  return std::make_unique<control::FileTrajectory>(name);
}

std::unique_ptr<control::Trajectory> checkedTrajectory(
    const std::string& name, const model::Model& nominal, const config::RigConfig& rig,
    const Settings& s, const TrajectoryOptions& o, double check_s, std::string& why) {
  std::unique_ptr<control::Trajectory> traj;
  try {
    traj = makeTrajectory(name, rig.nominal.home, o);
  } catch (const std::runtime_error& e) {  // a file's line and reason
    why = e.what();
    return nullptr;
  }
  why = control::checkTrajectory(nominal, *traj, check_s, s.ctc.period_s,
                                 trajectoryLimitsFor(rig, s));
  return why.empty() ? std::move(traj) : nullptr;
}

void writeCsvHeader(std::FILE* f) {
  std::fprintf(f,
               "cycle,t_s,state,sync_counter,faults,cause,tpdo_missing,heartbeat_lost,nmt_lost,"
               "tpdo_conflict,foreign_syncs");
  for (const char* k :
       {"L", "L_ref", "L_pred", "Ldot_est", "f_cmd", "f_pm", "statusword", "controlword"})
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",%s%d", k, i);
  std::fprintf(f,
               ",x,y,z,alpha,beta,gamma,fk_iterations,saturated,sync_ns,tpdo_last_after_sync_ns,"
               "wakeup_latency_ns,compute_ns,overruns\n");
}

void writeCsvRow(std::FILE* f, const CycleRecord& r) {
  std::fprintf(f, "%lld,%.17g,%s,%u,%u,%u,%u,%u,%u,%u,%u", static_cast<long long>(r.cycle), r.t_s,
               toString(r.state), r.sync_counter, r.faults, r.cause, r.tpdo_missing,
               r.heartbeat_lost, r.nmt_lost, r.tpdo_conflict, r.foreign_syncs);
  for (const Vec6* v : {&r.L_m, &r.L_ref_m, &r.L_pred_m, &r.Ldot_est_m_s, &r.force_N})
    for (int i = 0; i < 6; ++i) std::fprintf(f, ",%.17g", (*v)(i));
  for (int i = 0; i < 6; ++i)
    std::fprintf(f, ",%d", r.force_per_mille[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 6; ++i) std::fprintf(f, ",%u", r.statusword[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 6; ++i) std::fprintf(f, ",%u", r.controlword[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 6; ++i) std::fprintf(f, ",%.17g", r.pose(i));
  std::fprintf(f, ",%d,%d,%lld,%lld,%lld,%lld,%llu\n", r.fk_iterations, r.saturated ? 1 : 0,
               static_cast<long long>(r.sync_ns), static_cast<long long>(r.tpdo_last_after_sync_ns),
               static_cast<long long>(r.wakeup_latency_ns), static_cast<long long>(r.compute_ns),
               static_cast<unsigned long long>(r.overruns));
}

std::array<std::pair<const char*, std::uint64_t>, 6> anomalyCounts(const master::MasterCounters& m,
                                                                   const TpdoCounters& t) {
  return {{{"duplicate_tpdos", t.duplicates},
           {"conflicting_tpdos", t.conflicts},
           {"foreign_syncs", m.foreign_syncs},
           {"malformed_frames", m.malformed_frames},
           {"unexpected_nmt", m.unexpected_nmt},
           {"late_tpdos", t.late}}};
}

}  // namespace stewart::controller
