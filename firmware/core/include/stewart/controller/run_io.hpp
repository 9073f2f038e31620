// What the controller process and the SIL share around the Controller: the trajectory named on
// the command line, and one CSV row per cycle (the same columns in both, so a lockstep HIL run
// and the SIL can be compared value by value). Formatting only: the caller owns the FILE.
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "stewart/control/trajectory.hpp"
#include "stewart/controller/controller.hpp"

namespace stewart::controller {

struct TrajectoryOptions {
  double circle_radius_m = 0.01;  ///< docs/control.md: 10 mm is feasible, 20 mm is refused
  double circle_period_s = 2.0;
  double circle_ramp_s = 1.0;
  double step_z_m = 0.005;
  double step_at_s = 0.2;
};

/// hold | circle | step | a CSV file (control::FileTrajectory). Throws std::runtime_error.
std::unique_ptr<control::Trajectory> makeTrajectory(const std::string& name, const Vec6& home,
                                                    const TrajectoryOptions& o);

/// makeTrajectory, then the start-up check (control::checkTrajectory with `nominal` against
/// trajectoryLimitsFor(rig, s) every period over `check_s`): the trajectory, or nullptr with `why`
/// set (a file's line and reason, or the first violation and where it comes from).
std::unique_ptr<control::Trajectory> checkedTrajectory(
    const std::string& name, const model::Model& nominal, const config::RigConfig& rig,
    const Settings& s, const TrajectoryOptions& o, double check_s, std::string& why);

void writeCsvHeader(std::FILE* f);
/// All doubles with 17 significant digits (exact round trip).
void writeCsvRow(std::FILE* f, const CycleRecord& r);
/// The bus-anomaly counters of the master and the TPDO intake by their summary names
/// (stewart-controller's and stewart-sil's JSON summaries): duplicate_tpdos, conflicting_tpdos,
/// foreign_syncs, malformed_frames, unexpected_nmt, late_tpdos.
std::array<std::pair<const char*, std::uint64_t>, 6> anomalyCounts(const master::MasterCounters& m,
                                                                   const TpdoCounters& t);

}  // namespace stewart::controller
