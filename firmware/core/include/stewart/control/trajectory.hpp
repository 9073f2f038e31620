// Reference trajectories in task space (pose, twist, twist rate; base frame) and their check
// against leg stroke, the conditioning of H and the force limits before a run starts.
#pragma once

#include <string>
#include <vector>

#include "stewart/model/dynamics.hpp"

namespace stewart::control {

using model::Vec3;
using model::Vec6;

struct Reference {
  Vec6 pose = Vec6::Zero();       ///< [m, rad]
  Vec6 twist = Vec6::Zero();      ///< [m/s, rad/s]
  Vec6 twist_dot = Vec6::Zero();  ///< [m/s^2, rad/s^2]
};

class Trajectory {
 public:
  virtual ~Trajectory() = default;
  virtual Reference at(double t_s) const = 0;
  virtual std::string describe() const = 0;
  /// Where time t_s comes from in the trajectory's source, for an error message ("lines 7-8"
  /// of a file); "" where there is no source.
  virtual std::string where(double t_s) const {
    (void)t_s;
    return "";
  }
};

/// Holds a pose.
class HoldTrajectory final : public Trajectory {
 public:
  explicit HoldTrajectory(const Vec6& pose) : pose_(pose) {}
  Reference at(double) const override { return {pose_, Vec6::Zero(), Vec6::Zero()}; }
  std::string describe() const override;

 private:
  Vec6 pose_;
};

/// A circle of the platform origin in the horizontal plane through `start` (orientation held),
/// starting at `start`, its centre at start - radius e_x. The phase rate rises smoothly from 0 to 2
/// pi / period over `ramp_s` (phi_dot = Omega s(t/ramp), s a quintic smoothstep), so the reference
/// starts at rest.
class CircleTrajectory final : public Trajectory {
 public:
  CircleTrajectory(const Vec6& start_pose, double radius_m, double period_s, double ramp_s);
  Reference at(double t_s) const override;
  std::string describe() const override;

 private:
  Vec6 centre_;
  double r_, omega_, ramp_;
};

/// A step of the pose by `delta` at `t_step_s`, shaped by a quintic over `rise_s` (0: a true
/// step, infinite acceleration avoided by the quintic only).
class StepTrajectory final : public Trajectory {
 public:
  StepTrajectory(const Vec6& start, const Vec6& delta, double t_step_s, double rise_s);
  Reference at(double t_s) const override;
  std::string describe() const override;

 private:
  Vec6 start_, delta_;
  double t0_, rise_;
};

/// A time series of poses from a CSV file (t, x, y, z, alpha, beta, gamma), interpolated with
/// cubic Hermite splines; velocities and accelerations by differentiation. Built at start-up.
class FileTrajectory final : public Trajectory {
 public:
  /// Throws std::runtime_error naming the file, line and reason.
  explicit FileTrajectory(const std::string& path);
  Reference at(double t_s) const override;
  std::string describe() const override;
  /// The samples t_s lies between: "line N" at a sample's time, else "lines N-M".
  std::string where(double t_s) const override;
  double duration() const { return t_.back() - t_.front(); }

 private:
  std::string path_;
  std::vector<int> line_;  ///< each sample's line in the file
  std::vector<double> t_;
  std::vector<Vec6> x_, v_;
};

/// Another trajectory slowed down to rest along its own path: from its time `s0_s` on, its clock
/// runs at a rate r falling from 1 to 0 over `stop_s` as 1 - (3 x^2 - 2 x^3), x = t / stop_s
/// (no step in acceleration at either end), then holds where that ends (s0 + stop_s / 2). Pose,
/// twist and twist rate are the inner ones at the scaled time, times r and its derivative, so the
/// reference stays consistent: at constant path speed v the platform decelerates at up to
/// 1.5 v / stop_s and comes to rest v stop_s / 2 further along its path.
class SlowdownTrajectory final : public Trajectory {
 public:
  SlowdownTrajectory() = default;
  SlowdownTrajectory(const Trajectory& inner, double s0_s, double stop_s)
      : inner_(&inner), s0_(s0_s), stop_(stop_s) {}
  Reference at(double t_s) const override;
  std::string describe() const override;

 private:
  const Trajectory* inner_ = nullptr;
  double s0_ = 0, stop_ = 1;
};

struct TrajectoryLimits {
  Vec6 min_length_m = Vec6::Zero();
  Vec6 max_length_m = Vec6::Constant(1e9);
  double max_cond_H = 1e9;
  double max_force_N = 1e9;
  double max_speed_m_per_s = 1e9;  ///< every leg's speed |Ldot| [m/s]
};

/// Samples the trajectory every `dt_s` over [0, duration_s] with the nominal model: leg stroke,
/// leg speed, cond H and the inverse-dynamics forces. Returns "" if feasible, else the first
/// violation, with where it comes from (Trajectory::where) and the reason.
std::string checkTrajectory(const model::Model& model, const Trajectory& traj, double duration_s,
                            double dt_s, const TrajectoryLimits& limits);

}  // namespace stewart::control
