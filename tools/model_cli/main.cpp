// stewart-model: the platform model as a command, printing JSON (CSV for `simulate`), so that
// tools and independent checks (tests/python) can use the very same model as the C++ code.
#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stewart/cli/cli.hpp"
#include "stewart/config/config.hpp"
#include "stewart/model/dynamics.hpp"
#include "stewart/model/integrator.hpp"

namespace {

using namespace stewart::model;
namespace config = stewart::config;
using Json = nlohmann::ordered_json;

[[noreturn]] void usage(const std::string& msg) {
  stewart::cli::fail("stewart-model", msg);
}

/// An Eigen vector as a JSON array, a matrix as an array of rows (NaN and infinity as null).
template <class Derived>
Json eig(const Eigen::MatrixBase<Derived>& m) {
  const auto num = [](double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); };
  Json out = Json::array();
  if (m.cols() == 1) {
    for (Eigen::Index i = 0; i < m.rows(); ++i) out.push_back(num(m(i, 0)));
    return out;
  }
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    Json row = Json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(num(m(r, c)));
    out.push_back(row);
  }
  return out;
}

Vec6 vec6(const std::vector<double>& v) {
  return Eigen::Map<const Vec6>(v.data());
}

/// A 6-number option (a pose, a twist, six forces or lengths), each finite.
CLI::Option* six(CLI::App* app, const std::string& flag, std::vector<double>& v,
                 const std::string& what) {
  return app->add_option(flag, v, what)->expected(6)->check(stewart::cli::kFinite);
}

void printParams(const Parameters& p) {
  Eigen::Matrix<double, 6, 3> a, b;
  for (int i = 0; i < kLegs; ++i) {
    a.row(i) = p.a[i].transpose();
    b.row(i) = p.b[i].transpose();
  }
  const Json o = {{"a", eig(a)},       {"b", eig(b)},  {"m_p", p.m_p},       {"r_p", eig(p.r_p)},
                  {"I_p", eig(p.I_p)}, {"m_d", p.m_d}, {"m_u", p.m_u},       {"r_d", p.r_d},
                  {"r_u", p.r_u},      {"I_d", p.I_d}, {"I_u", p.I_u},       {"c_p", p.c_p},
                  {"c_s", p.c_s},      {"g", p.g},     {"home", eig(p.home)}};
  std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
}

struct SimulateArgs {
  std::vector<double> pose, twist, forces;
  double stiffness = 0.0, duration = -1.0, dt = -1.0;
  std::optional<double> gravity;
  bool frictionless = false;
};

int simulate(const Model& base, const SimulateArgs& a) {
  State x;
  x.pose = vec6(a.pose);
  x.twist = vec6(a.twist);
  const Vec6 f0 = vec6(a.forces);
  const double k = a.stiffness, duration = a.duration, dt = a.dt;
  const auto gravity = a.gravity;
  const bool frictionless = a.frictionless;
  if (dt > duration) usage("--dt S must be at most the duration");
  Parameters p = base.params();
  if (gravity) p.g = *gravity;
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
  using stewart::cli::kFinite;
  using stewart::cli::kNonNegative;
  using stewart::cli::kPositive;
  CLI::App app{
      "The platform model as a command, JSON on stdout (CSV for simulate). Angles in rad, "
      "lengths in m, forces in N; pose = x y z alpha beta gamma, R = Rx(alpha) Ry(beta) "
      "Rz(gamma); twist = vx vy vz wx wy wz in the base frame.",
      "stewart-model"};
  stewart::cli::conventions(app, "stewart-model ik --pose 0 0 0.395 0 0 0");
  // --config is the rig file, as in every tool; the model is the one it names (model.nominal,
  // or model.true with --model true), or --params FILE, a parameter file by itself.
  std::string rig_file = config::shippedConfigFile("rig.toml").string(), params_file;
  std::string which_model = "nominal";
  std::vector<std::string> rig_set;
  app.add_option("--config", rig_file, "rig file (docs/config.md)")->capture_default_str();
  app.add_option("--model", which_model,
                 "the rig file's model: nominal (the controller's, model.nominal) or true (the "
                 "plant's, model.true)")
      ->check(CLI::IsMember({"nominal", "true"}))
      ->capture_default_str();
  app.add_option("--params", params_file,
                 "a model parameter file instead of the rig file's (e.g. config/paper.toml)");
  stewart::cli::addSetFlag(app, rig_set);
  app.require_subcommand(0, 1);
  app.fallthrough();  // --config, --set and the rest also after the command

  CLI::App* c_params = app.add_subcommand("params", "the parameter set as JSON");
  std::vector<double> pose, twist, lengths, guess, forces;
  CLI::App* c_ik = app.add_subcommand("ik", "leg lengths L, Jacobian H and the legs' end points");
  six(c_ik, "--pose", pose, "pose")->required();
  CLI::App* c_fk = app.add_subcommand("fk", "pose by Newton-Raphson from --guess (the home pose)");
  six(c_fk, "--lengths", lengths, "leg lengths [m]")->required();
  six(c_fk, "--guess", guess, "start pose");
  CLI::App* c_dyn = app.add_subcommand("dynamics", "L, Ldot, H, J, eta, A, B");
  six(c_dyn, "--pose", pose, "pose")->required();
  six(c_dyn, "--twist", twist, "twist")->required();
  CLI::App* c_st = app.add_subcommand("statics", "leg forces f that hold the pose at rest");
  six(c_st, "--pose", pose, "pose")->required();
  SimulateArgs sim;
  CLI::App* c_sim = app.add_subcommand(
      "simulate", "RK4, CSV on stdout (every step); leg i gets f_i - K (L_i - L_i(0)) [N]");
  six(c_sim, "--pose", sim.pose, "initial pose")->required();
  six(c_sim, "--twist", sim.twist, "initial twist")->required();
  six(c_sim, "--forces", sim.forces, "leg forces [N]")->required();
  c_sim->add_option("--stiffness", sim.stiffness, "leg spring K [N/m]")->check(kNonNegative);
  c_sim->add_option("--gravity", sim.gravity, "overrides g [m/s^2]")->check(kNonNegative);
  c_sim->add_flag("--no-friction", sim.frictionless, "c_p = c_s = 0");
  c_sim->add_option("--duration", sim.duration, "seconds of trajectory time, simulated [s]")
      ->required()
      ->check(kPositive);
  c_sim->add_option("--dt", sim.dt, "step [s]")->required()->check(kPositive);
  std::optional<double> lin_gravity;
  CLI::App* c_lin =
      app.add_subcommand("linearize", "eigenvalues of the open loop linearised at rest");
  six(c_lin, "--pose", pose, "pose")->required();
  six(c_lin, "--forces", forces, "leg forces [N]")->required();
  c_lin->add_option("--gravity", lin_gravity, "overrides g [m/s^2]")->check(kFinite);
  CLI::App* c_rig = app.add_subcommand("rig", "the parsed rig configuration as JSON");
  std::string rig_write;
  c_rig->add_option("--write", rig_write,
                    "write the rig file as the loader read it (its values, the --set overrides, "
                    "the defaults of optional keys) to FILE, after validating it");
  stewart::cli::parse(app, argc, argv);
  if (app.get_subcommands().empty())
    usage("missing COMMAND (params, ik, fk, dynamics, statics, simulate, linearize or rig)");

  if (c_rig->parsed()) {
    const config::RigConfig c = config::loadRigConfig(rig_file, config::parseOverrides(rig_set));
    if (!rig_write.empty()) {
      std::ofstream out(rig_write);
      out << "# " << c.file.string() << " as stewart-model rig read it (--set applied)\n"
          << c.resolved_toml << '\n';
      if (!out) usage("cannot write --write " + rig_write);
    }
    for (const auto& w : c.warnings) std::cerr << "stewart-model: warning: " << w << '\n';
    const Json o = {
        {"file", c.file.string()},
        {"nominal_file", c.nominal_file.string()},
        {"true_file", c.true_file.string()},
        {"legs",
         {{"zero_length_m", eig(c.legs.zero_length_m)},
          {"min_length_m", c.legs.min_length_m},
          {"max_length_m", c.legs.max_length_m}}},
        {"drive",
         {{"encoder_resolution_m", c.drive.encoder_resolution_m},
          {"rated_force_N", c.drive.rated_force_N},
          {"max_force_per_mille", static_cast<int>(c.drive.max_force_per_mille)},
          {"max_force_N", c.drive.maxForceN()},
          {"force_time_constant_s", c.drive.force_time_constant_s}}},
        {"bus",
         {{"interface", c.bus.interface},
          {"kind", config::toString(c.bus.kind)},
          {"nominal_bitrate_bps", static_cast<double>(c.bus.nominal_bitrate_bps)},
          {"data_bitrate_bps", static_cast<double>(c.bus.data_bitrate_bps)},
          {"budget_ceiling", c.bus.budget_ceiling}}},
        {"control",
         {{"rate_hz", c.control.rate_hz},
          {"observer_omega_rad_s", c.control.observer_omega_rad_s},
          {"disturbance_observer_omega_rad_s", c.control.disturbance_observer_omega_rad_s},
          {"force_quantiser", c.control.error_feedback_quantiser ? "error_feedback" : "round"},
          {"fk_tolerance_m", c.control.fk_tolerance_m},
          {"max_force_rate_N_per_s", c.control.max_force_rate_N_per_s},
          {"max_cond_H", c.control.max_cond_H},
          {"outer_loop", config::toString(c.control.outer_loop)},
          {"pd", {{"omega_r_rad_s", c.control.pd.omega_r_rad_s}, {"xi", c.control.pd.xi}}},
          {"lqr",
           {{"q_position", c.control.lqr.q_position},
            {"q_velocity", c.control.lqr.q_velocity},
            {"r", c.control.lqr.r}}}}},
        // Every key of the file as the loader read it (with --set and the defaults).
        {"resolved", Json::parse(c.resolved_json)},
    };
    std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
    return 0;
  }

  Parameters chosen;
  if (!params_file.empty()) {
    if (!rig_set.empty()) usage("--set changes the rig file, which --params replaces");
    const config::LoadedParameters loaded = config::loadParameters(params_file);
    for (const auto& w : loaded.warnings) std::cerr << "stewart-model: warning: " << w << '\n';
    chosen = loaded.params;
  } else {
    const config::RigConfig c = config::loadRigConfig(rig_file, config::parseOverrides(rig_set));
    for (const auto& w : c.warnings) std::cerr << "stewart-model: warning: " << w << '\n';
    chosen = which_model == "true" ? c.truth : c.nominal;
  }
  const Model model(chosen);

  if (c_params->parsed()) {
    printParams(model.params());
    return 0;
  }
  if (c_ik->parsed()) {
    KinematicsData kin;
    inverseKinematics(model, vec6(pose), kin);
    // The legs' end points in the base frame [m]: B_i, and A_i = p + R a_i (what a viewer draws).
    Eigen::Matrix<double, 6, 3> base_anchor, platform_anchor;
    for (int i = 0; i < kLegs; ++i) {
      base_anchor.row(i) = model.params().b[i].transpose();
      platform_anchor.row(i) = (vec6(pose).head<3>() + kin.Ra[i]).transpose();
    }
    const Json o = {{"L", eig(kin.L)},
                    {"H", eig(kin.H)},
                    {"cond_H", conditionNumber(kin.H)},
                    {"base_anchor_m", eig(base_anchor)},
                    {"platform_anchor_m", eig(platform_anchor)}};
    std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
    return 0;
  }
  if (c_fk->parsed()) {
    const Vec6 L = vec6(lengths);
    const Vec6 start = guess.empty() ? model.params().home : vec6(guess);
    if (L.minCoeff() <= 0.0) usage("--lengths must all be > 0 m");
    KinematicsData kin;
    const FkResult r = forwardKinematics(model, L, start, FkOptions{}, kin);
    Json o = {{"converged", r.converged()}, {"status", toString(r.status)}};
    if (r.converged()) o["pose"] = eig(r.pose);
    o["iterations"] = r.iterations;
    o["residual"] = r.residual_m;
    o["rcond"] = r.rcond;
    std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
    if (!r.converged()) {
      std::cerr << "stewart-model: error: forward kinematics failed: " << toString(r.status)
                << " after " << r.iterations << " iterations (residual " << r.residual_m << " m)\n";
      return 1;
    }
    return 0;
  }
  if (c_dyn->parsed()) {
    DynamicsData d;
    computeDynamics(model, vec6(pose), vec6(twist), d);
    const Json o = {{"L", eig(d.kin.L)},
                    {"Ldot", eig(d.Ldot)},
                    {"H", eig(d.kin.H)},
                    {"J", eig(d.J)},
                    {"eta", eig(d.eta)},
                    {"A", eig(d.A)},
                    {"B", eig(d.B)},
                    {"kinetic", kineticEnergy(d)},
                    {"potential", gravitationalEnergy(model, d.kin, vec6(pose))}};
    std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
    return 0;
  }
  if (c_st->parsed()) {
    DynamicsData d;
    const Vec6 f = staticForces(model, vec6(pose), d);
    std::cout << Json{{"f", eig(f)}, {"L", eig(d.kin.L)}}.dump() << '\n';
    return 0;
  }
  if (c_sim->parsed()) return simulate(model, sim);
  // linearize
  const Vec6 f = vec6(forces);
  Parameters p = model.params();
  if (lin_gravity) p.g = *lin_gravity;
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
  x0 << vec6(pose), Vec6::Zero();
  Eigen::Matrix<double, 12, 12> Jac;
  const double h = 1e-6;
  for (int j = 0; j < 12; ++j) {
    Eigen::Matrix<double, 12, 1> xp = x0, xm = x0;
    xp(j) += h;
    xm(j) -= h;
    Jac.col(j) = (rate(xp) - rate(xm)) / (2 * h);
  }
  // Dynamic size: a fixed 12 x 12 EigenSolver took a minute of this file's compile time.
  const Eigen::EigenSolver<Eigen::MatrixXd> es(Eigen::MatrixXd{Jac});
  const Json o = {{"eigenvalues_real", eig(es.eigenvalues().real().eval())},
                  {"eigenvalues_imag", eig(es.eigenvalues().imag().eval())},
                  {"max_real", es.eigenvalues().real().maxCoeff()}};
  std::cout << o.dump(-1, ' ', false, Json::error_handler_t::replace) << '\n';
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError>("stewart-model",
                                                             [&] { return run(argc, argv); });
}
