// stewart-sil: the whole rig in one process. The controller application of firmware/core (CANopen
// master, enable sequence, CTC, supervisor) and plant_sim's plant (six emulated CiA 402 drives
// around the true dynamics, lockstep) on in-memory buses joined by the fault bridge's rule engine
// (--faults), with simulated time: the same frames in the same order as a lockstep HIL run on
// vcan, which therefore gives the same numbers.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "stewart/cli/cli.hpp"
#include "stewart/config/config.hpp"
#include "stewart/controller/controller.hpp"
#include "stewart/controller/run_io.hpp"
#include "stewart/faultbridge/summary.hpp"
#include "stewart/sil/sil_rig.hpp"
#include "stewart/sil/stall_spec.hpp"

namespace {

using namespace stewart;

[[noreturn]] void usage(const std::string& m) {
  stewart::cli::fail("stewart-sil", m);
}

struct Options {
  std::string config = config::shippedConfigFile("rig.toml").string(), scenario,
              trajectory = "hold", outer_loop, csv, faults;
  std::vector<std::string> stalls;  ///< --stall, in the order given
  std::vector<double> resets_s;     ///< --fault-reset, run times [s], not decreasing
  std::vector<std::string> set;     ///< --set section.key=value
  double duration_s = 2.0, rate_hz = -1;
  controller::TrajectoryOptions traj;
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app{
      "Runs stewart-controller's cycle and stewart-plant's drives and dynamics in one "
      "process over the in-memory bus, in lockstep with simulated time: boot, SDO "
      "configuration, enable sequence, the trajectory for --duration seconds, the safe "
      "stop. Prints a JSON summary; --csv writes one row per cycle (the columns of "
      "stewart-controller --csv).",
      "stewart-sil"};
  stewart::cli::conventions(
      app, "stewart-sil --trajectory circle --outer-loop lqr --duration 4 --csv results/sil.csv");
  stewart::cli::addRunFlags(app,
                            {o.config, o.trajectory, o.outer_loop, o.csv, o.duration_s, o.rate_hz,
                             o.traj.circle_radius_m, o.traj.circle_period_s, o.set});
  app.add_option("--scenario", o.scenario, "plant scenario (docs/plant.md)");
  app.add_option("--faults", o.faults,
                 "fault rules (TOML, docs/fault-bridge.md), applied by stewart-faultbridge's rule "
                 "engine between the controller's and the plant's in-memory buses in simulated "
                 "time; the JSON's `faults` counts each rule's applications");
  app.add_option("--stall", o.stalls,
                 "AT_S:PERIODS[:NODES[:after-sync]]: after the cycle at AT_S s of the run the "
                 "controller misses PERIODS grid points while the platform moves on, and in the "
                 "cycle after it the TPDO1 of each node in NODES (digits 1-6, e.g. 3456) comes "
                 "after the deadline, before the next SYNC (with after-sync: after it, and those "
                 "nodes' answers to it after its law): a stall of the whole rig "
                 "(docs/control.md \"Stalls\"). Repeatable, "
                 "AT_S not decreasing: each stall after the cycle that ended the one before, so "
                 "the same AT_S twice gives two stalls back to back");
  app.add_option("--fault-reset", o.resets_s,
                 "AT_S: the fault reset (SIGUSR1 of stewart-controller) in the first cycle at or "
                 "after AT_S s of the run; repeatable, not decreasing. With it a reaction does "
                 "not end the run: the safe stop comes at --duration. The JSON's `resets` says "
                 "what each did")
      ->check(CLI::NonNegativeNumber);
  stewart::cli::parse(app, argc, argv);
  for (std::size_t i = 1; i < o.resets_s.size(); ++i)
    if (o.resets_s[i] < o.resets_s[i - 1])
      usage("--fault-reset " + std::to_string(o.resets_s[i]) +
            ": before the --fault-reset given before it");
  if (!(o.duration_s > 0)) usage("--duration must be > 0");
  return o;
}

int run(const Options& o) {
  std::vector<sil::StallSpec> stalls;
  for (const std::string& text : o.stalls) {
    std::string why;
    const auto st = sil::parseStall(text, why);
    if (!st) usage("--stall " + why);
    stalls.push_back(*st);
    if (stalls.size() > 1 && stalls.back().at_s < stalls[stalls.size() - 2].at_s)
      usage("--stall '" + text + "': AT_S is before the --stall given before it");
  }
  config::RigConfig rig = config::loadRigConfig(o.config, config::parseOverrides(o.set));
  if (o.rate_hz > 0) rig.control.rate_hz = o.rate_hz;
  if (!o.outer_loop.empty())
    rig.control.outer_loop =
        o.outer_loop == "pd" ? config::OuterLoop::kPd : config::OuterLoop::kLqr;
  const config::Scenario scenario =
      o.scenario.empty() ? config::Scenario{} : config::loadScenario(o.scenario);
  const controller::Settings settings = controller::settingsFor(rig);
  const model::Model nominal(rig.nominal);
  std::string why;
  const auto traj = controller::checkedTrajectory(o.trajectory, nominal, rig, settings, o.traj,
                                                  o.duration_s, why);
  if (!traj) {
    std::fprintf(stderr, "stewart-sil: error: trajectory refused: %s\n", why.c_str());
    return 2;
  }

  const config::FaultRules faults =
      o.faults.empty() ? config::FaultRules{} : config::loadFaultRules(o.faults);
  // Each rule's first and last application: the SYNC the bridge had seen (the catalog's first
  // affected cycle) [SYNCs].
  std::vector<std::int64_t> first_sync(faults.rules.size(), -1), last_sync(faults.rules.size(), -1);
  sil::SilRig sim(rig, scenario, settings, nominal, *traj, faults,
                  [&](const faultbridge::Injection& in) {
                    const auto k = static_cast<std::size_t>(in.rule);
                    if (first_sync[k] < 0) first_sync[k] = in.sync;
                    last_sync[k] = in.sync;
                  });
  controller::Controller& ctl = sim.controller();
  std::FILE* csv = nullptr;
  if (!o.csv.empty()) {
    csv = std::fopen(o.csv.c_str(), "w");
    if (!csv) usage("cannot write --csv " + o.csv);
    controller::writeCsvHeader(csv);
  }
  const auto wall0 = std::chrono::steady_clock::now();
  sim.boot();
  double sum_e2 = 0, max_e = 0, peak_f = 0;
  long n_e = 0, cycles = 0, saturated = 0;
  bool stop_sent = false;
  std::size_t next_stall = 0;  // stalls[next_stall] is the next to come
  int stalled_periods = 0;
  // The platform from the cycle the stop was asked for (or the reaction began) to the end:
  // how far its origin [m] and orientation [rad] moved (plant truth).
  model::Vec6 pose_at_stop = model::Vec6::Zero();
  double stop_move_m = 0, stop_turn_rad = 0;
  std::size_t next_reset = 0;
  bool reset_taken = false;  // the tracking error is the trajectory's only before
  nlohmann::ordered_json resets = nlohmann::ordered_json::array();
  nlohmann::ordered_json reactions = nlohmann::ordered_json::array();
  bool was_reacting = false;
  // Each reaction's excursion: the platform from the cycle it began until a fault reset took
  // (or the end), as stop_move_m (plant truth) [m, rad].
  bool in_reaction = false;
  model::Vec6 pose_at_reaction = model::Vec6::Zero();
  std::vector<double> reaction_move_m, reaction_turn_rad;
  while (!ctl.finished()) {
    const controller::CycleRecord& r = sim.cycle();
    ++cycles;
    if (csv) controller::writeCsvRow(csv, r);
    if (in_reaction) {
      const model::Vec6 dp = sim.plant().state().pose - pose_at_reaction;
      reaction_move_m.back() = std::max(reaction_move_m.back(), dp.head<3>().norm());
      reaction_turn_rad.back() =
          std::max(reaction_turn_rad.back(), dp.tail<3>().cwiseAbs().maxCoeff());
    }
    const bool reacting = r.state == controller::RunState::kReacting;
    if (reacting && !was_reacting) {
      const auto& v = ctl.supervisor().verdict();
      reactions.push_back(
          {{"cycle", v.latched_cycle}, {"cause", v.cause ? control::faultName(v.cause) : ""}});
      in_reaction = true;
      pose_at_reaction = sim.plant().state().pose;
      reaction_move_m.push_back(0.0);
      reaction_turn_rad.push_back(0.0);
    }
    was_reacting = reacting;
    if (r.state == controller::RunState::kRunning && !reset_taken) {
      // The error at this SYNC: the reference at t_k (the record's is for t_k+1).
      model::KinematicsData kin;
      model::inverseKinematics(nominal, traj->at(r.t_s).pose, kin);
      const model::Vec6 e = kin.L - sim.plant().truth().L;
      sum_e2 += e.squaredNorm();
      n_e += 6;
      max_e = std::max(max_e, e.cwiseAbs().maxCoeff());
      peak_f = std::max(peak_f, r.force_N.cwiseAbs().maxCoeff());
      saturated += r.saturated;
    }
    if (stop_sent) {
      const model::Vec6 dp = sim.plant().state().pose - pose_at_stop;
      stop_move_m = std::max(stop_move_m, dp.head<3>().norm());
      stop_turn_rad = std::max(stop_turn_rad, dp.tail<3>().cwiseAbs().maxCoeff());
    }
    if (next_stall < stalls.size() && r.state == controller::RunState::kRunning &&
        r.t_s >= stalls[next_stall].at_s) {
      sim.stall(stalls[next_stall].periods, stalls[next_stall].late_nodes,
                stalls[next_stall].across_sync);
      stalled_periods += stalls[next_stall].periods;
      ++next_stall;
    }
    while (next_reset < o.resets_s.size() && r.t_s >= o.resets_s[next_reset]) {
      const bool ok = ctl.resetFaults();
      reset_taken = reset_taken || ok;
      in_reaction = in_reaction && !ok;
      resets.push_back({{"at_s", r.t_s},
                        {"cycle", r.cycle},
                        {"accepted", ok},
                        {"message", ok ? ctl.resetNote() : ctl.resetRefusal()}});
      ++next_reset;
    }
    const bool stop_on_reaction = o.resets_s.empty() && r.state == controller::RunState::kReacting;
    if (!stop_sent && (r.t_s >= o.duration_s || stop_on_reaction)) {
      ctl.requestStop();
      stop_sent = true;
      pose_at_stop = sim.plant().state().pose;
    }
  }
  if (csv) std::fclose(csv);
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const auto& sv = ctl.supervisor().verdict();
  const auto& ps = sim.plant().stats();
  nlohmann::ordered_json j = {
      {"trajectory", traj->describe()},
      {"outer_loop", config::toString(rig.control.outer_loop)},
      {"kp", settings.ctc.gains.kp},
      {"kd", settings.ctc.gains.kd},
      {"rate_hz", rig.control.rate_hz},
      {"state", controller::toString(ctl.state())},
      {"error", ctl.error()},
      {"cycles", cycles},
      {"run_start_cycle", ctl.runStartCycle()},
      {"rms_error_m", n_e ? std::sqrt(sum_e2 / static_cast<double>(n_e)) : 0.0},
      {"max_error_m", max_e},
      {"peak_force_N", peak_f},
      {"saturated_cycles", saturated},
      {"reaction", sv.cause != 0},
      {"cause", sv.cause ? control::faultName(sv.cause) : ""},
      {"latched_cycle", sv.latched_cycle},
      {"released", sim.plant().released()},
      {"stop_move_m", stop_move_m},
      {"stop_turn_rad", stop_turn_rad},
      {"stop_excursion_max_m", ps.stop_excursion_max_m},
      {"stop_saturations", ps.stop_saturations},
      {"brake_closings", ps.brake_closings},
      {"brake_slips", ps.brake_slips},
  };
  for (std::size_t k = 0; k < reactions.size(); ++k) {
    reactions[k]["move_m"] = reaction_move_m[k];
    reactions[k]["turn_rad"] = reaction_turn_rad[k];
  }
  if (!o.resets_s.empty()) {
    j["reactions"] = reactions;  // each, where a reset may have cleared the one above
    j["resets"] = resets;
  }
  if (!o.faults.empty()) {
    nlohmann::ordered_json f =
        faultbridge::summary(faults, sim.bridge().stats(), static_cast<double>(sim.now()) * 1e-9);
    for (std::size_t k = 0; k < faults.rules.size(); ++k) {
      f["rules"][k]["first_sync"] = first_sync[k];
      f["rules"][k]["last_sync"] = last_sync[k];
    }
    j["faults"] = f;
  }
  if (!stalls.empty()) {
    j["stalled_periods"] = stalled_periods;
    j["stalls"] = next_stall;
  }
  // Every frame's way: what each endpoint sent, received and lost to a full queue, and what
  // the bridge still held at the end (a delay, a reorder, the modelled bus).
  const sil::SilRig::Links links = sim.links();
  const auto link = [](const can::TransportStats& t) {
    return nlohmann::ordered_json{
        {"sent", t.sent}, {"received", t.received}, {"queue_drops", t.queue_drops}};
  };
  const auto pending = sim.bridge().pending();
  j["links"] = {{"controller", link(links.controller)},
                {"bridge_controller_side", link(links.bridge_controller)},
                {"plant", link(links.plant)},
                {"bridge_plant_side", link(links.bridge_plant)},
                {"bridge_received",
                 {{"to_plant", sim.bridge().stats().received[0]},
                  {"to_controller", sim.bridge().stats().received[1]}}},
                {"bridge_forwarded",
                 {{"to_plant", sim.bridge().stats().forwarded[0]},
                  {"to_controller", sim.bridge().stats().forwarded[1]}}},
                {"bridge_send_failures", sim.bridge().stats().send_failures},
                {"bridge_pending", {{"to_plant", pending[0]}, {"to_controller", pending[1]}}}};
  for (const auto& [name, n] :
       controller::anomalyCounts(ctl.master().counters(), ctl.tpdoIntake().counters()))
    j[name] = n;
  j["wall_s"] = wall;
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) << '\n';
  return ctl.state() == controller::RunState::kFailed ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::config::ConfigError>(
      "stewart-sil", [&] { return run(parse(argc, argv)); });
}
