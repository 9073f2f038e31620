// Trajectories and their feasibility check (trajectory.hpp).
#include "stewart/control/trajectory.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace stewart::control {
namespace {

/// Quintic smoothstep s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] and its derivatives in u.
struct Smooth {
  double s, ds, dds;
};
Smooth smoothstep(double u) {
  if (u <= 0) return {0, 0, 0};
  if (u >= 1) return {1, 0, 0};
  const double u2 = u * u, u3 = u2 * u;
  return {10 * u3 - 15 * u3 * u + 6 * u3 * u2, 30 * u2 - 60 * u3 + 30 * u2 * u2,
          60 * u - 180 * u2 + 120 * u3};
}

std::string vec(const Vec6& v) {
  std::ostringstream os;
  os << "[" << v(0) << " " << v(1) << " " << v(2) << " " << v(3) << " " << v(4) << " " << v(5)
     << "]";
  return os.str();
}

}  // namespace

std::string HoldTrajectory::describe() const {
  return "hold pose " + vec(pose_);
}

CircleTrajectory::CircleTrajectory(const Vec6& start_pose, double radius_m, double period_s,
                                   double ramp_s)
    : centre_(start_pose), r_(radius_m), omega_(2 * M_PI / period_s), ramp_(ramp_s) {
  centre_(0) -= radius_m;
  if (!(radius_m > 0) || !(period_s > 0) || !(ramp_s >= 0)) {
    throw std::invalid_argument("circle: need radius > 0, period > 0 and ramp >= 0");
  }
}

Reference CircleTrajectory::at(double t) const {
  // phi_dot = Omega s(t / ramp): phi = Omega * integral of s; integral of the quintic
  // smoothstep from 0 to u is u^4 (5/2 - 3u + u^2), times ramp.
  double phi = 0, phi_dot = 0, phi_ddot = 0;
  if (t > 0 && t < ramp_) {
    const double u = t / ramp_;
    const Smooth sm = smoothstep(u);
    phi = omega_ * ramp_ * u * u * u * u * (2.5 - 3 * u + u * u);
    phi_dot = omega_ * sm.s;
    phi_ddot = omega_ * sm.ds / ramp_;
  } else if (t >= ramp_ && t > 0) {
    phi = omega_ * (0.5 * ramp_ + (t - ramp_));  // the ramp covers half its length in phase
    phi_dot = omega_;
  }
  Reference r;
  r.pose = centre_;
  const double c = std::cos(phi), s = std::sin(phi);
  r.pose(0) += r_ * c;
  r.pose(1) += r_ * s;
  r.twist(0) = -r_ * s * phi_dot;
  r.twist(1) = r_ * c * phi_dot;
  r.twist_dot(0) = -r_ * (c * phi_dot * phi_dot + s * phi_ddot);
  r.twist_dot(1) = r_ * (-s * phi_dot * phi_dot + c * phi_ddot);
  return r;
}

std::string CircleTrajectory::describe() const {
  std::ostringstream os;
  os << "circle radius " << r_ << " m, period " << 2 * M_PI / omega_ << " s, ramp " << ramp_
     << " s, centre " << vec(centre_);
  return os.str();
}

StepTrajectory::StepTrajectory(const Vec6& start, const Vec6& delta, double t_step_s, double rise_s)
    : start_(start), delta_(delta), t0_(t_step_s), rise_(rise_s) {}

Reference StepTrajectory::at(double t) const {
  Reference r;
  if (rise_ <= 0) {
    r.pose = t >= t0_ ? start_ + delta_ : start_;
    return r;
  }
  const Smooth sm = smoothstep((t - t0_) / rise_);
  r.pose = start_ + sm.s * delta_;
  // The pose rates: angles are small, so the angular velocity is E(theta) theta_dot.
  const Vec6 xd = sm.ds / rise_ * delta_, xdd = sm.dds / (rise_ * rise_) * delta_;
  const model::Mat3 E = model::angularVelocityMap(r.pose.tail<3>());
  r.twist << xd.head<3>(), E * xd.tail<3>();
  r.twist_dot << xdd.head<3>(), E * xdd.tail<3>();
  return r;
}

std::string StepTrajectory::describe() const {
  std::ostringstream os;
  os << "step by " << vec(delta_) << " at " << t0_ << " s over " << rise_ << " s";
  return os.str();
}

FileTrajectory::FileTrajectory(const std::string& path) : path_(path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the trajectory file");
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#' || std::isalpha(static_cast<unsigned char>(line[0])))
      continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    // strtod, not operator>>: it reads "nan" and "inf", which are then refused by name.
    double v[7];
    int got = 0;
    const char* p = line.c_str();
    for (char* end = nullptr; got < 7; p = end) {
      v[got] = std::strtod(p, &end);
      if (end == p) break;
      ++got;
    }
    while (*p == ' ' || *p == '\t' || *p == '\r') ++p;
    if (got < 7 || *p != '\0') {
      throw std::runtime_error(path + ":" + std::to_string(n) +
                               ": expected 7 numbers t x y z alpha beta gamma");
    }
    const double t = v[0];
    const Vec6 x = Eigen::Map<const Vec6>(v + 1);
    if (!x.allFinite() || !std::isfinite(t)) {
      throw std::runtime_error(path + ":" + std::to_string(n) +
                               ": not a finite number (NaN or infinity) in t x y z alpha beta "
                               "gamma");
    }
    if (!t_.empty() && !(t > t_.back())) {
      throw std::runtime_error(path + ":" + std::to_string(n) + ": times must increase");
    }
    t_.push_back(t);
    x_.push_back(x);
    line_.push_back(n);
  }
  if (t_.size() < 2) throw std::runtime_error(path + ": need at least 2 samples");
  // Catmull-Rom style tangents, zero at the ends (start and stop at rest).
  v_.assign(t_.size(), Vec6::Zero());
  for (std::size_t i = 1; i + 1 < t_.size(); ++i)
    v_[i] = (x_[i + 1] - x_[i - 1]) / (t_[i + 1] - t_[i - 1]);
}

Reference FileTrajectory::at(double t) const {
  Reference r;
  const double tt = std::clamp(t - t_.front(), 0.0, duration()) + t_.front();
  std::size_t i = static_cast<std::size_t>(std::upper_bound(t_.begin(), t_.end(), tt) - t_.begin());
  i = std::clamp<std::size_t>(i, 1, t_.size() - 1) - 1;
  const double h = t_[i + 1] - t_[i], u = (tt - t_[i]) / h;
  const double h00 = 2 * u * u * u - 3 * u * u + 1, h10 = u * u * u - 2 * u * u + u;
  const double h01 = -2 * u * u * u + 3 * u * u, h11 = u * u * u - u * u;
  const double d00 = (6 * u * u - 6 * u) / h, d10 = 3 * u * u - 4 * u + 1;
  const double d01 = (-6 * u * u + 6 * u) / h, d11 = 3 * u * u - 2 * u;
  const double e00 = (12 * u - 6) / (h * h), e10 = (6 * u - 4) / h;
  const double e01 = (-12 * u + 6) / (h * h), e11 = (6 * u - 2) / h;
  r.pose = h00 * x_[i] + h10 * h * v_[i] + h01 * x_[i + 1] + h11 * h * v_[i + 1];
  Vec6 xd = d00 * x_[i] + d10 * v_[i] + d01 * x_[i + 1] + d11 * v_[i + 1];
  Vec6 xdd = e00 * x_[i] + e10 * v_[i] + e01 * x_[i + 1] + e11 * v_[i + 1];
  if (t < t_.front() || t > t_.back()) xd.setZero(), xdd.setZero();
  const model::Mat3 E = model::angularVelocityMap(r.pose.tail<3>());
  r.twist << xd.head<3>(), E * xd.tail<3>();
  r.twist_dot << xdd.head<3>(), E * xdd.tail<3>();
  return r;
}

std::string FileTrajectory::where(double t) const {
  const double tt = std::clamp(t, t_.front(), t_.back());  // at() holds the ends
  const auto hi = std::lower_bound(t_.begin(), t_.end(), tt);
  const auto k = static_cast<std::size_t>(hi - t_.begin());
  if (k >= t_.size()) return "line " + std::to_string(line_.back());
  if (*hi == tt || k == 0) return "line " + std::to_string(line_[k]);
  return "lines " + std::to_string(line_[k - 1]) + "-" + std::to_string(line_[k]);
}

std::string FileTrajectory::describe() const {
  return "file " + path_ + " (" + std::to_string(t_.size()) + " samples, " +
         std::to_string(duration()) + " s)";
}

std::string checkTrajectory(const model::Model& model, const Trajectory& traj, double duration_s,
                            double dt_s, const TrajectoryLimits& lim) {
  model::DynamicsData d;
  const long n = static_cast<long>(std::ceil(duration_s / dt_s));
  for (long k = 0; k <= n; ++k) {
    const double t = static_cast<double>(k) * dt_s;
    const Reference r = traj.at(t);
    model::computeDynamics(model, r.pose, r.twist, d);
    // The message's start, written only for a refusal (every period it took longer than the
    // check itself).
    std::ostringstream os;
    auto at = [&]() -> std::ostringstream& {
      os << traj.describe() << ": at t = " << t << " s";
      if (const std::string w = traj.where(t); !w.empty()) os << " (" << w << ")";
      os << ", ";
      return os;
    };
    for (int i = 0; i < model::kLegs; ++i) {
      if (d.kin.L(i) < lim.min_length_m(i) || d.kin.L(i) > lim.max_length_m(i)) {
        at() << "leg " << i + 1 << " is " << d.kin.L(i) << " m, outside its stroke ["
             << lim.min_length_m(i) << ", " << lim.max_length_m(i) << "] m";
        return os.str();
      }
    }
    int leg = 0;
    if (const double v = d.Ldot.cwiseAbs().maxCoeff(&leg); !(v <= lim.max_speed_m_per_s)) {
      at() << "leg " << leg + 1 << " moves at " << v << " m/s, above the actuator's "
           << lim.max_speed_m_per_s << " m/s (drive.max_speed_m_per_s)";
      return os.str();
    }
    const double cond = model::conditionNumber(d.kin.H);
    if (cond > lim.max_cond_H) {
      at() << "cond(H) = " << cond << " exceeds " << lim.max_cond_H << " (near a singularity)";
      return os.str();
    }
    const Vec6 f = model::inverseDynamics(d, r.twist_dot);
    const double fmax = f.cwiseAbs().maxCoeff();
    if (!(fmax <= lim.max_force_N)) {
      at() << "the model needs " << fmax << " N, above the maximum force " << lim.max_force_N
           << " N";
      return os.str();
    }
  }
  return "";
}

Reference SlowdownTrajectory::at(double t_s) const {
  const double x = std::clamp(t_s / stop_, 0.0, 1.0);
  const double rate = 1.0 - x * x * (3.0 - 2.0 * x);                     // ds/dt
  const double rate_dot = -6.0 * x * (1.0 - x) / stop_;                  // d2s/dt2
  const double s = s0_ + stop_ * (x - x * x * x + 0.5 * x * x * x * x);  // s0 + integral of rate
  const Reference in = inner_->at(s);
  Reference r;
  r.pose = in.pose;
  r.twist = in.twist * rate;
  r.twist_dot = in.twist_dot * rate * rate + in.twist * rate_dot;
  return r;
}

std::string SlowdownTrajectory::describe() const {
  return "slowing down to rest over " + std::to_string(stop_) + " s: " + inner_->describe();
}

}  // namespace stewart::control
