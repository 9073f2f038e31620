// stewart::cli: what every executable's main() shares, on CLI11: --help and --version, errors
// that name the flag ("NAME: error: MESSAGE (see NAME --help)") and exit code 2.
#pragma once

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <functional>
#include <string>
#include <vector>

namespace stewart::cli {

/// The project's version (CMake's project version).
inline constexpr const char* kVersion = STEWART_HIL_VERSION;

/// The project's conventions on an app constructed as CLI::App app{DESCRIPTION, NAME}: an
/// `example` line after the options, and --version.
inline void conventions(CLI::App& app, const std::string& example = "") {
  app.set_version_flag("--version", app.get_name() + " " + kVersion);
  if (!example.empty()) app.footer("example: " + example);
  app.get_formatter()->column_width(28);
}

/// Prints "NAME: error: MESSAGE (see NAME --help)" on stderr and exits with 2.
[[noreturn]] inline void fail(const std::string& name, const std::string& message) {
  std::fprintf(stderr, "%s: error: %s (see %s --help)\n", name.c_str(), message.c_str(),
               name.c_str());
  std::exit(2);
}

/// Parses the command line: --help and --version print and exit 0; a bad flag or value exits
/// through fail() with CLI11's message, which names the flag.
inline void parse(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    std::exit(app.exit(e));
  } catch (const CLI::CallForAllHelp& e) {
    std::exit(app.exit(e));
  } catch (const CLI::CallForVersion& e) {
    std::exit(app.exit(e));
  } catch (const CLI::RequiredError& e) {
    // CLI11 checks what is required before what is extra; an unknown flag is the better news.
    const std::vector<std::string> extra = app.remaining();
    if (extra.empty()) fail(app.get_name(), e.what());
    std::string list;
    for (const auto& x : extra) list += (list.empty() ? "" : " ") + x;
    fail(app.get_name(), "the following argument was not expected: " + list);
  } catch (const CLI::ParseError& e) {
    fail(app.get_name(), e.what());
  }
}

/// A number that is finite (CLI11 converts "nan" and "inf" to doubles; no rig quantity is
/// either) and passes `ok`; else "expects a number EXPECTS, got 'TEXT'".
inline CLI::Validator finiteNumber(bool (*ok)(double), const std::string& expects,
                                   const std::string& name) {
  return CLI::Validator(
      [ok, expects](std::string& s) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(s, v) || !std::isfinite(v) || !ok(v))
          return "expects a" + expects + ", got '" + s + "'";
        return {};
      },
      name);
}
inline const CLI::Validator kFinite =
    finiteNumber([](double) { return true; }, " finite number", "FINITE");
inline const CLI::Validator kNonNegative =
    finiteNumber([](double v) { return v >= 0; }, " number >= 0", ">=0");
inline const CLI::Validator kPositive =
    finiteNumber([](double v) { return v > 0; }, " number > 0", ">0");

/// An LCM URL that keeps the traffic on this machine: a udpm:// (multicast) URL must carry
/// ttl=0; other providers (file://, memq://) pass.
inline const CLI::Validator kLocalLcmUrl(
    [](std::string& url) -> std::string {
      if (url.rfind("udpm://", 0) == 0 && url.find("ttl=0") == std::string::npos)
        return url + " must carry ttl=0 (nothing may leave this machine)";
      return {};
    },
    "URL");

/// --can IFACE: the one SocketCAN interface a tool works on. `what` completes the help text
/// (e.g. "(default: the rig file's bus.interface)").
inline CLI::Option* addCanFlag(CLI::App& app, std::string& iface, const std::string& what = "") {
  return app.add_option("--can", iface, "SocketCAN interface" + (what.empty() ? "" : " " + what))
      ->type_name("IFACE");
}

/// --wall-limit S: a limit on the tool's wall-clock time, never trajectory time (--duration is
/// always seconds of the run's trajectory). 0 or absent: until SIGINT/SIGTERM.
inline void addWallLimitFlag(CLI::App& app, double& wall_limit_s) {
  app.add_option("--wall-limit", wall_limit_s,
                 "stop as on SIGTERM after this many seconds of wall time [s] (default: until "
                 "SIGINT/SIGTERM)")
      ->check(kPositive);
}

/// Where the flags of a rig run go (stewart-controller and stewart-sil share them).
struct RunFlagTargets {
  std::string& config;            ///< --config RIG.toml
  std::string& trajectory;        ///< --trajectory hold|circle|step|FILE
  std::string& outer_loop;        ///< --outer-loop lqr|pd ("" : the rig file's)
  std::string& csv;               ///< --csv FILE
  double& duration_s;             ///< --duration [s] of trajectory time
  double& rate_hz;                ///< --rate [Hz] (< 0: the rig file's)
  double& circle_radius_m;        ///< --circle-radius [m]
  double& circle_period_s;        ///< --circle-period [s]
  std::vector<std::string>& set;  ///< --set section.key=value, repeatable
};

/// --set section.key=value (repeatable): a rig-file value for this run, validated by the loader
/// as the file's own (config::parseOverrides, config::loadRigConfig).
inline void addSetFlag(CLI::App& app, std::vector<std::string>& set) {
  app.add_option("--set", set,
                 "override a rig-file value for this run: section.key=value (TOML, or a bare "
                 "word as a string), e.g. --set control.rate_hz=250; repeatable")
      ->type_name("KEY=VALUE")
      ->allow_extra_args(false);
}

/// The flags of a rig run, one definition for every tool that runs the controller.
inline void addRunFlags(CLI::App& app, const RunFlagTargets& t) {
  app.add_option("--config", t.config, "rig file (docs/config.md)")->capture_default_str();
  app.add_option("--trajectory", t.trajectory, "hold, circle, step or a trajectory FILE")
      ->capture_default_str();
  app.add_option("--outer-loop", t.outer_loop, "lqr or pd (default: the rig file's)")
      ->check(CLI::IsMember({"lqr", "pd"}));
  app.add_option("--rate", t.rate_hz, "control rate [Hz] (default: the rig file's)")
      ->check(kPositive);
  app.add_option("--duration", t.duration_s, "seconds of trajectory time [s]")
      ->check(kNonNegative)
      ->capture_default_str();
  app.add_option("--circle-radius", t.circle_radius_m, "circle radius [m]")
      ->check(kPositive)
      ->capture_default_str();
  app.add_option("--circle-period", t.circle_period_s, "circle period [s]")
      ->check(kPositive)
      ->capture_default_str();
  app.add_option("--csv", t.csv, "one row per cycle");
  addSetFlag(app, t.set);
}

/// Runs `body` (a main()'s work); an exception that escapes it is reported as one line
/// "NAME: error: WHAT", with exit code 2 if it is one of `BadInput` (a broken rig file, an
/// interface that cannot be opened: the user's input) and 1 otherwise (a run-time failure).
/// Every main() of the project is `return guarded<...>(NAME, [&] { ... });`.
template <typename... BadInput>
int guarded(const std::string& name, const std::function<int()>& body) {
  try {
    return body();
  } catch (const std::exception& e) {
    const bool input = (false || ... || (dynamic_cast<const BadInput*>(&e) != nullptr));
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.what());
    return input ? 2 : 1;
  }
}

}  // namespace stewart::cli
