// stewart-model: the platform model as a command, printing JSON (CSV for `simulate`), so that
// tools and independent checks (tests/python) can use the very same model as the C++ code.
#include <Eigen/Eigenvalues>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "json.hpp"
#include "stewart/config/config.hpp"
#include "stewart/model/dynamics.hpp"
#include "stewart/model/integrator.hpp"

namespace {

using stewart::cli::JsonObject;
using namespace stewart::model;
namespace config = stewart::config;

constexpr const char* kUsage = R"(usage: stewart-model [--config PARAMS.toml] COMMAND [options]

Commands (angles in rad, lengths in m, forces in N; pose = x y z alpha beta gamma,
R = Rx(alpha) Ry(beta) Rz(gamma); twist = vx vy vz wx wy wz in the base frame):
  params                                   the parameter set as JSON
  ik --pose POSE                           leg lengths L and Jacobian H
  fk --lengths L1..L6 [--guess POSE]       pose by Newton-Raphson (guess: the home pose)
  dynamics --pose POSE --twist TWIST       L, Ldot, H, J, eta, A, B
  statics --pose POSE                      leg forces f that hold POSE at rest
  simulate --pose POSE --twist TWIST --forces f1..f6 [--stiffness K] [--gravity G]
           [--no-friction] --duration S --dt S
                                           RK4; CSV on stdout (every step); leg i gets
                                           f_i - K (L_i - L_i(0)) [N]; G overrides g [m/s^2]
  linearize --pose POSE --forces f1..f6 [--gravity G]
                                           eigenvalues of the open loop linearised at rest
  rig [--rig RIG.toml]                     the parsed rig configuration as JSON

Examples:
  stewart-model ik --pose 0 0 0.395 0 0 0
  stewart-model fk --lengths 0.6124 0.4659 0.4207 0.7662 0.5371 0.4940
  stewart-model simulate --pose 0 0 0.395 0 0 0 --twist 0 0 0.01 0 0 0 \
      --forces 0 0 0 0 0 0 --stiffness 20000 --gravity 0 --duration 0.1 --dt 1e-4
)";

struct UsageError {
  std::string message;
};

[[noreturn]] void usage(const std::string& msg) {
  throw UsageError{msg};
}

double parseNumber(const std::string& flag, const std::string& s) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v)) {
    usage(flag + " expects a finite number, got '" + s + "'");
  }
  return v;
}

/// Flags with their values: "--pose" -> 6 strings and so on.
class Args {
 public:
  Args(int argc, char** argv, int first) {
    for (int i = first; i < argc; ++i) items_.emplace_back(argv[i]);
  }
  /// Consumes `--flag v1 .. vn`; nullopt if absent.
  template <int N>
  std::optional<Eigen::Matrix<double, N, 1>> vec(const std::string& flag) {
    for (size_t i = 0; i < items_.size(); ++i) {
      if (items_[i] != flag) continue;
      Eigen::Matrix<double, N, 1> v;
      for (int k = 0; k < N; ++k) {
        const size_t j = i + 1 + static_cast<size_t>(k);
        if (j >= items_.size() || items_[j].rfind("--", 0) == 0) {
          usage(flag + " expects " + std::to_string(N) + " number" + (N > 1 ? "s" : "") + ", got " +
                std::to_string(k));
        }
        v(k) = parseNumber(flag, items_[j]);
      }
      items_.erase(items_.begin() + static_cast<long>(i),
                   items_.begin() + static_cast<long>(i) + N + 1);
      return v;
    }
    return std::nullopt;
  }
  template <int N>
  Eigen::Matrix<double, N, 1> required(const std::string& flag) {
    auto v = vec<N>(flag);
    if (!v) usage("missing " + flag);
    return *v;
  }
  std::optional<double> scalar(const std::string& flag) {
    auto v = vec<1>(flag);
    if (!v) return std::nullopt;
    return (*v)(0);
  }
  std::optional<std::string> text(const std::string& flag) {
    for (size_t i = 0; i < items_.size(); ++i) {
      if (items_[i] != flag) continue;
      if (i + 1 >= items_.size()) usage(flag + " expects a value");
      std::string v = items_[i + 1];
      items_.erase(items_.begin() + static_cast<long>(i),
                   items_.begin() + static_cast<long>(i) + 2);
      return v;
    }
    return std::nullopt;
  }
  bool flag(const std::string& name) {
    for (size_t i = 0; i < items_.size(); ++i) {
      if (items_[i] == name) {
        items_.erase(items_.begin() + static_cast<long>(i));
        return true;
      }
    }
    return false;
  }
  void finish() const {
    if (!items_.empty()) usage("unexpected argument '" + items_.front() + "'");
  }

 private:
  std::vector<std::string> items_;
};

void printParams(const Parameters& p) {
  Eigen::Matrix<double, 6, 3> a, b;
  for (int i = 0; i < kLegs; ++i) {
    a.row(i) = p.a[i].transpose();
    b.row(i) = p.b[i].transpose();
  }
  JsonObject o;
  o.add("a", a).add("b", b).add("m_p", p.m_p).add("r_p", p.r_p).add("I_p", p.I_p);
  o.add("m_d", p.m_d).add("m_u", p.m_u).add("r_d", p.r_d).add("r_u", p.r_u);
  o.add("I_d", p.I_d).add("I_u", p.I_u).add("c_p", p.c_p).add("c_s", p.c_s).add("g", p.g);
  o.add("home", p.home);
  std::cout << o.str() << '\n';
}

int simulate(const Model& base, Args& args) {
  State x;
  x.pose = args.required<6>("--pose");
  x.twist = args.required<6>("--twist");
  const Vec6 f0 = args.required<6>("--forces");
  const double k = args.scalar("--stiffness").value_or(0.0);
  const auto gravity = args.scalar("--gravity");
  const bool frictionless = args.flag("--no-friction");
  const double duration = args.scalar("--duration").value_or(-1.0);
  const double dt = args.scalar("--dt").value_or(-1.0);
  args.finish();
  if (duration <= 0.0) usage("--duration S must be given and > 0");
  if (dt <= 0.0 || dt > duration) usage("--dt S must be given, > 0 and at most the duration");
  if (k < 0.0) usage("--stiffness K must be >= 0 N/m");
  Parameters p = base.params();
  if (gravity) {
    if (*gravity < 0.0) usage("--gravity G must be >= 0 m/s^2");
    p.g = *gravity;
  }
  if (frictionless) {
    p.c_p = 0.0;
    p.c_s = 0.0;
  }
  const Model model(p);
  DynamicsData d;
  inverseKinematics(model, x.pose, d.kin);
  const Vec6 L0 = d.kin.L;
  auto forces = [&](double, const DynamicsData& dd) -> Vec6 { return f0 - k * (dd.kin.L - L0); };

  std::printf("t,x,y,z,alpha,beta,gamma,vx,vy,vz,wx,wy,wz");
  for (int i = 1; i <= kLegs; ++i) std::printf(",L%d", i);
  for (int i = 1; i <= kLegs; ++i) std::printf(",Ldot%d", i);
  std::printf(",kinetic,potential\n");
  const long steps = std::lround(duration / dt);
  for (long n = 0;; ++n) {
    const double t = static_cast<double>(n) * dt;
    computeDynamics(model, x.pose, x.twist, d);
    if (!x.pose.allFinite() || !x.twist.allFinite() || d.kin.L.minCoeff() <= 0.0) {
      std::fprintf(stderr, "stewart-model: error: simulation diverged at t = %.6f s\n", t);
      return 1;
    }
    std::printf("%.9g", t);
    for (int i = 0; i < 6; ++i) std::printf(",%.17g", x.pose(i));
    for (int i = 0; i < 6; ++i) std::printf(",%.17g", x.twist(i));
    for (int i = 0; i < 6; ++i) std::printf(",%.17g", d.kin.L(i));
    for (int i = 0; i < 6; ++i) std::printf(",%.17g", d.Ldot(i));
    std::printf(",%.17g,%.17g\n", kineticEnergy(d), gravitationalEnergy(model, d.kin, x.pose));
    if (n >= steps) break;
    x = rk4Step(model, x, t, dt, forces, d);
  }
  return 0;
}

int run(int argc, char** argv) {
  int i = 1;
  std::filesystem::path params_file = config::shippedConfigFile("paper.toml");
  if (i < argc && std::string(argv[i]) == "--config") {
    if (i + 1 >= argc) usage("--config expects a parameter file");
    params_file = argv[i + 1];
    i += 2;
  }
  if (i >= argc) usage("missing COMMAND");
  const std::string cmd = argv[i];
  if (cmd == "-h" || cmd == "--help" || cmd == "help") {
    std::cout << kUsage;
    return 0;
  }
  Args args(argc, argv, i + 1);
  if (cmd == "rig") {
    const std::filesystem::path rig_file = args.text("--rig").value_or(config::shippedConfigFile("rig.toml"));
    args.finish();
    const config::RigConfig c = config::loadRigConfig(rig_file);
    for (const auto& w : c.warnings) std::cerr << "stewart-model: warning: " << w << '\n';
    JsonObject o;
    o.add("file", c.file.string()).add("nominal_file", c.nominal_file.string());
    o.add("true_file", c.true_file.string());
    o.object("legs", [&](JsonObject& l) {
      l.add("zero_length_m", c.legs.zero_length_m).add("min_length_m", c.legs.min_length_m);
      l.add("max_length_m", c.legs.max_length_m);
    });
    o.object("drive", [&](JsonObject& dr) {
      dr.add("encoder_resolution_m", c.drive.encoder_resolution_m);
      dr.add("rated_force_N", c.drive.rated_force_N);
      dr.add("max_force_per_mille", static_cast<int>(c.drive.max_force_per_mille));
      dr.add("max_force_N", c.drive.maxForceN());
    });
    o.object("bus", [&](JsonObject& b) {
      b.add("interface", c.bus.interface).add("kind", config::toString(c.bus.kind));
      b.add("nominal_bitrate_bps", static_cast<double>(c.bus.nominal_bitrate_bps));
      b.add("data_bitrate_bps", static_cast<double>(c.bus.data_bitrate_bps));
      b.add("budget_ceiling", c.bus.budget_ceiling);
    });
    o.object("control", [&](JsonObject& ct) {
      ct.add("rate_hz", c.control.rate_hz);
      ct.add("observer_omega_rad_s", c.control.observer_omega_rad_s);
      ct.add("max_force_rate_N_per_s", c.control.max_force_rate_N_per_s);
      ct.add("max_cond_H", c.control.max_cond_H);
      ct.add("outer_loop", config::toString(c.control.outer_loop));
      ct.object("pd", [&](JsonObject& pd) {
        pd.add("omega_r_rad_s", c.control.pd.omega_r_rad_s).add("xi", c.control.pd.xi);
      });
      ct.object("lqr", [&](JsonObject& lq) {
        lq.add("q_position", c.control.lqr.q_position);
        lq.add("q_velocity", c.control.lqr.q_velocity).add("r", c.control.lqr.r);
      });
    });
    std::cout << o.str() << '\n';
    return 0;
  }

  const config::LoadedParameters loaded = config::loadParameters(params_file);
  for (const auto& w : loaded.warnings) std::cerr << "stewart-model: warning: " << w << '\n';
  const Model model(loaded.params);

  if (cmd == "params") {
    args.finish();
    printParams(model.params());
    return 0;
  }
  if (cmd == "ik") {
    const Vec6 pose = args.required<6>("--pose");
    args.finish();
    KinematicsData kin;
    inverseKinematics(model, pose, kin);
    JsonObject o;
    o.add("L", kin.L).add("H", kin.H).add("cond_H", conditionNumber(kin.H));
    std::cout << o.str() << '\n';
    return 0;
  }
  if (cmd == "fk") {
    const Vec6 L = args.required<6>("--lengths");
    const Vec6 guess = args.vec<6>("--guess").value_or(model.params().home);
    args.finish();
    if (L.minCoeff() <= 0.0) usage("--lengths must all be > 0 m");
    KinematicsData kin;
    const FkResult r = forwardKinematics(model, L, guess, FkOptions{}, kin);
    JsonObject o;
    o.add("converged", r.converged()).add("status", toString(r.status));
    if (r.converged()) o.add("pose", r.pose);
    o.add("iterations", r.iterations).add("residual", r.residual_m).add("rcond", r.rcond);
    std::cout << o.str() << '\n';
    if (!r.converged()) {
      std::cerr << "stewart-model: error: forward kinematics failed: " << toString(r.status)
                << " after " << r.iterations << " iterations (residual " << r.residual_m << " m)\n";
      return 1;
    }
    return 0;
  }
  if (cmd == "dynamics") {
    const Vec6 pose = args.required<6>("--pose");
    const Vec6 twist = args.required<6>("--twist");
    args.finish();
    DynamicsData d;
    computeDynamics(model, pose, twist, d);
    JsonObject o;
    o.add("L", d.kin.L).add("Ldot", d.Ldot).add("H", d.kin.H).add("J", d.J).add("eta", d.eta);
    o.add("A", d.A).add("B", d.B).add("kinetic", kineticEnergy(d));
    o.add("potential", gravitationalEnergy(model, d.kin, pose));
    std::cout << o.str() << '\n';
    return 0;
  }
  if (cmd == "statics") {
    const Vec6 pose = args.required<6>("--pose");
    args.finish();
    DynamicsData d;
    const Vec6 f = staticForces(model, pose, d);
    JsonObject o;
    o.add("f", f).add("L", d.kin.L);
    std::cout << o.str() << '\n';
    return 0;
  }
  if (cmd == "simulate") return simulate(model, args);
  if (cmd == "linearize") {
    const Vec6 pose = args.required<6>("--pose");
    const Vec6 f = args.required<6>("--forces");
    const auto gravity = args.scalar("--gravity");
    args.finish();
    Parameters p = model.params();
    if (gravity) p.g = *gravity;
    const Model m(p);
    // Central differences of the state rate d/dt [pose; twist] with the leg forces held.
    DynamicsData d;
    auto rate = [&](const Eigen::Matrix<double, 12, 1>& x) {
      const State s{x.head<6>(), x.tail<6>()};
      computeDynamics(m, s.pose, s.twist, d);
      const StateRate r = stateRate(s, f, Vec6::Zero(), d);
      Eigen::Matrix<double, 12, 1> out;
      out << r.pose_dot, r.twist_dot;
      return out;
    };
    Eigen::Matrix<double, 12, 1> x0;
    x0 << pose, Vec6::Zero();
    Eigen::Matrix<double, 12, 12> Jac;
    const double h = 1e-6;
    for (int j = 0; j < 12; ++j) {
      Eigen::Matrix<double, 12, 1> xp = x0, xm = x0;
      xp(j) += h;
      xm(j) -= h;
      Jac.col(j) = (rate(xp) - rate(xm)) / (2 * h);
    }
    const Eigen::EigenSolver<Eigen::Matrix<double, 12, 12>> es(Jac);
    JsonObject o;
    o.add("eigenvalues_real", es.eigenvalues().real().eval());
    o.add("eigenvalues_imag", es.eigenvalues().imag().eval());
    o.add("max_real", es.eigenvalues().real().maxCoeff());
    std::cout << o.str() << '\n';
    return 0;
  }
  usage("unknown command '" + cmd + "'");
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const UsageError& e) {
    std::cerr << "stewart-model: error: " << e.message << " (see stewart-model --help)\n";
    return 2;
  } catch (const config::ConfigError& e) {
    std::cerr << "stewart-model: error: " << e.what() << '\n';
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "stewart-model: error: " << e.what() << '\n';
    return 1;
  }
}
