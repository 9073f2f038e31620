#include "telemetry_writer.hpp"

#include "stewart/controller/run_io.hpp"
#include "stewart_lcm/controller_status_t.hpp"

namespace stewart::linux_rt {

void TelemetryWriter::loop() {
  Telemetry t;
  for (;;) {
    const bool done = done_.load(std::memory_order_acquire);
    bool any = false;
    while (ring_.pop(t)) {
      any = true;
      write(t);
    }
    if (done) break;
    if (!any) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  if (csv_) std::fflush(csv_);
}

void TelemetryWriter::write(const Telemetry& t) {
  const controller::CycleRecord& r = t.r;
  if (t.notice[0])
    std::fprintf(stderr, "stewart-controller: cycle %lld: %s\n", static_cast<long long>(r.cycle),
                 t.notice);
  // Each change of the run state, once (e.g. "enabling -> running": the drives hold; a timing
  // run starts its measurement there). Printed here, never from the tick.
  if (r.state != last_state_) {
    std::fprintf(stderr, "stewart-controller: cycle %lld: %s -> %s\n",
                 static_cast<long long>(r.cycle), controller::toString(last_state_),
                 controller::toString(r.state));
    last_state_ = r.state;
  }
  if (progress_s_ > 0) progress(r);
  if (csv_) controller::writeCsvRow(csv_, r);
  if (!lc_) return;
  stewart_lcm::controller_status_t m{};
  m.utime = r.sync_ns / 1000;
  m.seq = published_++;
  m.cycle = r.cycle;
  m.supervisor_state = r.state == controller::RunState::kReacting ? 2
                       : r.state == controller::RunState::kFailed ? 3
                                                                  : 0;
  for (int i = 0; i < 6; ++i) {
    const auto k = static_cast<std::size_t>(i);
    m.pose_m_rad[i] = r.pose(i);
    m.leg_length_m[i] = r.L_m(i);
    m.leg_length_ref_m[i] = r.L_ref_m(i);
    m.leg_velocity_m_s[i] = r.Ldot_est_m_s(i);
    m.force_cmd_n[i] = r.force_N(i);
    m.leg_length_pred_m[i] = r.L_pred_m(i);
    m.pose_ref_m_rad[i] = r.pose_ref(i);
    m.force_per_mille[i] = r.force_per_mille[k];
    m.statusword[i] = r.statusword[k];
  }
  m.fk_iterations = r.fk_iterations;
  m.overruns = static_cast<std::int64_t>(r.overruns);
  m.period_mean_s = t.period_mean_s;
  m.period_std_s = t.period_std_s;
  m.exec_mean_s = t.exec_mean_s;
  m.exec_std_s = t.exec_std_s;
  m.t_s = r.t_s;
  m.run_state = static_cast<std::int8_t>(r.state);
  m.faults = r.faults;
  m.cause = r.cause;
  m.tpdo_missing = r.tpdo_missing;
  m.wakeup_latency_ns = r.wakeup_latency_ns;
  m.tpdo_last_after_sync_ns = r.tpdo_last_after_sync_ns;
  m.compute_ns = r.compute_ns;
  m.heartbeat_lost = r.heartbeat_lost;
  m.nmt_lost = r.nmt_lost;
  m.tpdo_conflict = r.tpdo_conflict;
  m.foreign_syncs = r.foreign_syncs;
  for (std::size_t i = 0; i < r.bus_anomalies.size(); ++i)
    m.bus_anomalies[i] = static_cast<std::int64_t>(r.bus_anomalies[i]);
  lc_->publish("CONTROLLER_STATUS", &m);
}

void TelemetryWriter::progress(const controller::CycleRecord& r) {
  const auto now = std::chrono::steady_clock::now();
  if (now - last_progress_ < std::chrono::duration<double>(progress_s_)) return;
  last_progress_ = now;
  char total[32] = "";
  if (duration_s_ > 0) std::snprintf(total, sizeof total, " of %.6g s", duration_s_);
  std::fprintf(stderr, "stewart-controller: progress: cycle %lld, t %.3f s%s, %s\n",
               static_cast<long long>(r.cycle), r.t_s < 0 ? 0.0 : r.t_s, total,
               controller::toString(r.state));
}

}  // namespace stewart::linux_rt
