// TOML -> typed structs. The only place in the C++ code that reads configuration text.
#include "stewart/config/config.hpp"

#include <toml++/toml.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <tuple>
#include <variant>

#include "stewart/model/model.hpp"

namespace stewart::config {

ConfigError::ConfigError(std::string file, int line, std::string key, std::string value,
                         std::string reason)
    : std::runtime_error(file + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " +
                         key + (value.empty() ? std::string() : " = " + value) + ": " + reason),
      file_(std::move(file)),
      key_(std::move(key)),
      value_(std::move(value)),
      reason_(std::move(reason)),
      line_(line) {}

namespace {

using model::LegVectors;
using model::Mat3;
using model::Vec3;
using model::Vec6;

std::string shortest(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// A node as the message shows it: numbers in shortest round-trip form, arrays bracketed.
std::string show(const toml::node& n) {
  std::string s;
  if (const auto* arr = n.as_array()) {
    s = "[";
    for (size_t i = 0; i < arr->size(); ++i) s += (i ? ", " : "") + show(*arr->get(i));
    s += "]";
  } else if (const auto i = n.value_exact<std::int64_t>()) {
    s = std::to_string(*i);
  } else if (const auto d = n.value_exact<double>()) {
    s = shortest(*d);
  } else if (const auto str = n.value_exact<std::string>()) {
    s = "\"" + *str + "\"";
  } else if (const auto b = n.value_exact<bool>()) {
    s = *b ? "true" : "false";
  } else {
    std::ostringstream os;
    n.visit([&os](auto&& v) { os << v; });
    s = os.str();
  }
  if (s.size() > 90) s = s.substr(0, 87) + "...";
  return s;
}

/// The source name of a value a --set override gave (toml::parse's path for it).
constexpr std::string_view kSetSource = "--set";

bool fromSet(const toml::node& n) {
  const auto& path = n.source().path;
  return path && path->rfind(kSetSource, 0) == 0;
}

int lineOf(const toml::node& n) {
  return fromSet(n) ? 0 : static_cast<int>(n.source().begin.line);
}

/// The defaults the readers used for optional keys the file left out: (table path, key, value),
/// put into the resolved view once everything is read (RigConfig::resolved_toml).
using Defaults =
    std::vector<std::tuple<std::string, std::string, std::variant<double, std::string>>>;

/// Reads one table, remembering the keys it consumed so that unknown keys can be refused.
class TableReader {
 public:
  TableReader(const toml::table& t, std::string prefix, std::string file,
              Defaults* defaults = nullptr)
      : t_(t), prefix_(std::move(prefix)), file_(std::move(file)), defaults_(defaults) {}

  std::string path(std::string_view key) const {
    return prefix_.empty() ? std::string(key) : prefix_ + "." + std::string(key);
  }

  /// Refuses `key`: the file and line, or for a value a --set gave the file and "(--set)".
  [[noreturn]] void fail(std::string_view key, const toml::node* n, const std::string& why) const {
    const std::string where = n && fromSet(*n) ? file_ + " (--set)" : file_;
    throw ConfigError(where, n ? lineOf(*n) : lineOf(t_), path(key), n ? show(*n) : "", why);
  }

  const toml::node& require(std::string_view key, const char* what) {
    used_.insert(std::string(key));
    const toml::node* n = t_.get(key);
    if (!n) fail(key, nullptr, std::string("missing (required: ") + what + ")");
    return *n;
  }

  bool has(std::string_view key) const { return t_.contains(key); }
  bool boolean(std::string_view key, const char* what) {
    const toml::node& n = require(key, what);
    if (!n.is_boolean()) fail(key, &n, "expected true or false");
    return *n.value<bool>();
  }

  double number(std::string_view key, const char* what) {
    const toml::node& n = require(key, what);
    return toNumber(key, n, what);
  }

  /// An optional number; its default is recorded for the resolved view.
  double number(std::string_view key, double fallback, const char* what) {
    if (!has(key)) {
      used_.insert(std::string(key));
      if (defaults_) defaults_->emplace_back(prefix_, std::string(key), fallback);
      return fallback;
    }
    return number(key, what);
  }

  /// An optional string, recorded as number(key, fallback) is.
  std::string string(std::string_view key, std::string_view fallback,
                     std::initializer_list<const char*> allowed, const char* what) {
    if (!has(key)) {
      used_.insert(std::string(key));
      if (defaults_) defaults_->emplace_back(prefix_, std::string(key), std::string(fallback));
      return std::string(fallback);
    }
    return string(key, allowed, what);
  }

  double toNumber(std::string_view key, const toml::node& n, const char* what) const {
    const auto v = n.value<double>();
    if (!n.is_number() || !v) fail(key, &n, std::string("expected a number (") + what + ")");
    if (!std::isfinite(*v)) fail(key, &n, std::string("must be finite (") + what + ")");
    return *v;
  }

  std::int64_t integer(std::string_view key, std::int64_t lo, std::int64_t hi, const char* what) {
    const toml::node& n = require(key, what);
    const auto v = n.value_exact<std::int64_t>();
    if (!v) fail(key, &n, std::string("expected an integer (") + what + ")");
    if (*v < lo || *v > hi) {
      fail(key, &n,
           "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (" + what + ")");
    }
    return *v;
  }

  std::string string(std::string_view key, std::initializer_list<const char*> allowed,
                     const char* what) {
    const toml::node& n = require(key, what);
    const auto v = n.value_exact<std::string>();
    if (!v) fail(key, &n, std::string("expected a string (") + what + ")");
    if (allowed.size() == 0) return *v;
    std::string list;
    for (const char* a : allowed) {
      if (*v == a) return *v;
      list += (list.empty() ? "" : ", ") + std::string("\"") + a + "\"";
    }
    fail(key, &n, "must be one of " + list);
  }

  template <int N>
  Eigen::Matrix<double, N, 1> vector(std::string_view key, const char* what) {
    const toml::node& n = require(key, what);
    return toVector<N>(key, n, what);
  }

  template <int N>
  Eigen::Matrix<double, N, 1> toVector(std::string_view key, const toml::node& n,
                                       const char* what) const {
    const toml::array* arr = n.as_array();
    if (!arr || arr->size() != N) {
      fail(key, &n, "expected an array of " + std::to_string(N) + " numbers (" + what + ")");
    }
    Eigen::Matrix<double, N, 1> out;
    for (int i = 0; i < N; ++i) out(i) = toNumber(key, *arr->get(static_cast<size_t>(i)), what);
    return out;
  }

  /// An array of R rows of 3 numbers.
  template <int R>
  Eigen::Matrix<double, R, 3> rows3(std::string_view key, const char* what) {
    const toml::node& n = require(key, what);
    const toml::array* arr = n.as_array();
    if (!arr || arr->size() != R) {
      fail(key, &n, "expected " + std::to_string(R) + " rows of 3 numbers (" + what + ")");
    }
    Eigen::Matrix<double, R, 3> out;
    for (int i = 0; i < R; ++i) {
      out.row(i) = toVector<3>(key, *arr->get(static_cast<size_t>(i)), what).transpose();
    }
    return out;
  }

  TableReader sub(std::string_view key) {
    const toml::node& n = require(key, "a table");
    const toml::table* t = n.as_table();
    if (!t) fail(key, &n, "expected a table [" + path(key) + "]");
    return TableReader(*t, path(key), file_, defaults_);
  }

  /// Refuses every key that no reader consumed.
  void finish() const {
    for (auto&& [k, v] : t_) {
      if (!used_.count(std::string(k.str()))) {
        fail(k.str(), &v, "unknown key (a typo? see docs/config.md for the schema)");
      }
    }
  }

  const std::string& file() const { return file_; }
  const toml::array* array(std::string_view key) const { return t_.get_as<toml::array>(key); }

 private:
  const toml::table& t_;
  std::string prefix_;
  std::string file_;
  Defaults* defaults_;
  std::set<std::string> used_;
};

toml::table parseFile(const std::filesystem::path& file) {
  try {
    return toml::parse_file(file.string());
  } catch (const toml::parse_error& e) {
    const auto& src = e.source();
    if (!std::filesystem::exists(file)) {
      throw ConfigError(file.string(), 0, "(file)", "", "cannot open: no such file");
    }
    throw ConfigError(file.string(), static_cast<int>(src.begin.line), "(syntax)", "",
                      "TOML parse error at column " + std::to_string(src.begin.column) + ": " +
                          std::string(e.description()));
  }
}

LegVectors toLegVectors(const Eigen::Matrix<double, 6, 3>& m) {
  LegVectors out;
  for (int i = 0; i < model::kLegs; ++i) out[static_cast<size_t>(i)] = m.row(i).transpose();
  return out;
}

// Model symbol (as checkParameters names it) -> TOML key of the parameter file.
const std::map<std::string, std::string>& parameterKeys() {
  static const std::map<std::string, std::string> keys = {
      {"a", "geometry.a_m"},
      {"b", "geometry.b_m"},
      {"home", "geometry.home_pose"},
      {"m_p", "platform.mass_kg"},
      {"r_p", "platform.cog_m"},
      {"I_p", "platform.inertia_kg_m2"},
      {"m_d", "leg.lower_mass_kg"},
      {"m_u", "leg.upper_mass_kg"},
      {"r_d", "leg.lower_cog_from_base_m"},
      {"r_u", "leg.upper_cog_from_top_m"},
      {"I_d", "leg.lower_inertia_kg_m2"},
      {"I_u", "leg.upper_inertia_kg_m2"},
      {"c_p", "friction.prismatic_N_s_per_m"},
      {"c_s", "friction.joint_N_m_s_per_rad"},
      {"g", "environment.gravity_m_s2"},
  };
  return keys;
}

}  // namespace

LoadedParameters loadParameters(const std::filesystem::path& file) {
  const toml::table root = parseFile(file);
  TableReader top(root, "", file.string());
  LoadedParameters out;
  model::Parameters& p = out.params;
  {
    TableReader t = top.sub("geometry");
    p.a = toLegVectors(t.rows3<6>("a_m", "A_i in the platform frame, m"));
    p.b = toLegVectors(t.rows3<6>("b_m", "B_i in the base frame, m"));
    p.home = t.vector<6>("home_pose", "x y z in m, alpha beta gamma in rad");
    t.finish();
  }
  {
    TableReader t = top.sub("platform");
    p.m_p = t.number("mass_kg", "platform mass, kg");
    p.r_p = t.vector<3>("cog_m", "platform COG in the platform frame, m");
    const auto rows = t.rows3<3>("inertia_kg_m2", "inertia about the COG, platform frame, kg m^2");
    p.I_p = rows;
    t.finish();
  }
  {
    TableReader t = top.sub("leg");
    p.m_d = t.number("lower_mass_kg", "cylinder mass, kg");
    p.m_u = t.number("upper_mass_kg", "piston mass, kg");
    p.r_d = t.number("lower_cog_from_base_m", "cylinder COG distance from B_i, m");
    p.r_u = t.number("upper_cog_from_top_m", "piston COG distance from A_i, m");
    p.I_d = t.number("lower_inertia_kg_m2", "cylinder transverse inertia about its COG, kg m^2");
    p.I_u = t.number("upper_inertia_kg_m2", "piston transverse inertia about its COG, kg m^2");
    t.finish();
  }
  {
    TableReader t = top.sub("friction");
    p.c_p = t.number("prismatic_N_s_per_m", "viscous friction of the prismatic joint, N s/m");
    p.c_s = t.number("joint_N_m_s_per_rad", "viscous friction of each joint, N m s/rad");
    t.finish();
  }
  {
    TableReader t = top.sub("environment");
    p.g = t.number("gravity_m_s2", "gravity along -z, m/s^2");
    t.finish();
  }
  top.finish();

  for (const auto& issue : model::checkParameters(p)) {
    const auto it = parameterKeys().find(issue.key);
    const std::string key = it == parameterKeys().end() ? issue.key : it->second;
    if (issue.severity == model::ParameterIssue::Severity::kError) {
      const toml::node* n = root.at_path(key).node();
      throw ConfigError(file.string(), n ? lineOf(*n) : 0, key, issue.value, issue.reason);
    }
    out.warnings.push_back(file.string() + ": " + key + " = " + issue.value + ": " + issue.reason);
  }
  return out;
}

Override parseOverride(const std::string& text) {
  const auto eq = text.find('=');
  const std::string key = text.substr(0, eq);
  const bool dotted = key.find('.') != std::string::npos && key.front() != '.' &&
                      key.back() != '.' && key.find("..") == std::string::npos;
  if (eq == std::string::npos || eq == 0 || !dotted)
    throw ConfigError("--set", 0, text, "",
                      "expected section.key=value (a TOML value; a bare word is a string), e.g. "
                      "control.rate_hz=250 or bus.interface=can0");
  return {key, text.substr(eq + 1)};
}

std::vector<Override> parseOverrides(const std::vector<std::string>& texts) {
  std::vector<Override> out;
  for (const auto& t : texts) out.push_back(parseOverride(t));
  return out;
}

namespace {

/// Puts each override into `root` (tables made where missing), before anything reads it: the
/// loader then validates it as it does the file's own values.
void applyOverrides(toml::table& root, const std::vector<Override>& overrides,
                    const std::filesystem::path& file) {
  for (const Override& o : overrides) {
    const std::string source = std::string(kSetSource) + " " + o.key;
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + o.value, std::string_view(source));
    } catch (const toml::parse_error&) {
      // Not a TOML value: a bare word is the string it spells (bus.interface=can0).
      if (o.value.find_first_of("'\n") != std::string::npos)
        throw ConfigError(file.string() + " (--set)", 0, o.key, o.value,
                          "neither a TOML value nor a bare word");
      parsed = toml::parse("v = '" + o.value + "'", std::string_view(source));
    }
    toml::node* value = parsed.get("v");
    if (!value)
      throw ConfigError(file.string() + " (--set)", 0, o.key, o.value, "not one TOML value");
    toml::table* at = &root;
    std::string_view rest = o.key;
    for (std::size_t dot; (dot = rest.find('.')) != std::string_view::npos;
         rest = rest.substr(dot + 1)) {
      const std::string_view part = rest.substr(0, dot);
      if (!at->contains(part)) at->insert(part, toml::table{});
      at = at->get_as<toml::table>(part);
      if (!at)
        throw ConfigError(file.string() + " (--set)", 0, o.key, o.value,
                          "'" + std::string(part) + "' is a value, not a table");
    }
    at->insert_or_assign(rest, std::move(*value));
  }
}

}  // namespace

RigConfig loadRigConfig(const std::filesystem::path& file, const std::vector<Override>& overrides) {
  toml::table root = parseFile(file);
  applyOverrides(root, overrides, file);
  Defaults defaults;
  TableReader top(root, "", file.string(), &defaults);
  RigConfig cfg;
  cfg.file = file;
  const std::filesystem::path dir = file.parent_path();
  {
    TableReader t = top.sub("model");
    cfg.nominal_file = dir / t.string("nominal", {}, "controller's parameter file, relative path");
    cfg.true_file = dir / t.string("true", {}, "plant's parameter file, relative path");
    t.finish();
  }
  LoadedParameters nominal = loadParameters(cfg.nominal_file);
  LoadedParameters truth = loadParameters(cfg.true_file);
  cfg.nominal = nominal.params;
  cfg.truth = truth.params;
  cfg.warnings = nominal.warnings;
  if (cfg.true_file != cfg.nominal_file) {
    cfg.warnings.insert(cfg.warnings.end(), truth.warnings.begin(), truth.warnings.end());
  }

  {
    TableReader t = top.sub("drive");
    cfg.drive.encoder_resolution_m = t.number("encoder_resolution_m", "one count of 0x6064, m");
    if (cfg.drive.encoder_resolution_m <= 0.0 || cfg.drive.encoder_resolution_m > 1e-3) {
      t.fail("encoder_resolution_m", root["drive"]["encoder_resolution_m"].node(),
             "must be in (0, 1e-3] m");
    }
    cfg.drive.rated_force_N = t.number("rated_force_N", "0x6076, N");
    // 0x6076 is a u32 in mN.
    if (cfg.drive.rated_force_N <= 0.0 || cfg.drive.rated_force_N * 1000.0 > 4294967295.0) {
      t.fail("rated_force_N", root["drive"]["rated_force_N"].node(),
             "must be > 0 and fit 0x6076 (u32 in mN, at most 4294967 N)");
    }
    cfg.drive.max_force_per_mille = static_cast<std::uint16_t>(
        t.integer("max_force_per_mille", 1, 65535, "0x6072, per-mille of the rated force"));
    cfg.drive.max_speed_m_per_s = t.number("max_speed_m_per_s", "rated leg speed, m/s");
    cfg.drive.force_time_constant_s =
        t.number("force_time_constant_s", 5e-4, "the drive's force loop lag as modelled, s");
    if (!(cfg.drive.force_time_constant_s >= 0.0) || cfg.drive.force_time_constant_s > 1.0)
      t.fail("force_time_constant_s", root["drive"]["force_time_constant_s"].node(),
             "must be in [0, 1] s");
    if (!(cfg.drive.max_speed_m_per_s > 0.0))
      t.fail("max_speed_m_per_s", root["drive"]["max_speed_m_per_s"].node(), "must be > 0 m/s");
    cfg.drive.quick_stop_deceleration_m_per_s2 =
        t.number("quick_stop_deceleration_m_per_s2", "0x6085, m/s^2");
    // 0x6085 is a u32 in increments/s^2, and 0 would never stop.
    if (const double inc =
            cfg.drive.quick_stop_deceleration_m_per_s2 / cfg.drive.encoder_resolution_m;
        !(inc >= 1.0 && inc <= 4294967295.0)) {
      t.fail("quick_stop_deceleration_m_per_s2",
             root["drive"]["quick_stop_deceleration_m_per_s2"].node(),
             "must be > 0 and fit 0x6085 (u32 in increments/s^2: at least one increment/s^2, "
             "at most 4294967295)");
    }
    t.finish();
  }
  {
    TableReader t = top.sub("legs");
    cfg.legs.zero_length_m = t.vector<6>("zero_length_m", "leg length at encoder count 0, m");
    cfg.legs.min_length_m = t.vector<6>("min_length_m", "shortest allowed leg length, m");
    cfg.legs.max_length_m = t.vector<6>("max_length_m", "longest allowed leg length, m");
    cfg.legs.stroke_m = t.vector<6>("stroke_m", "mechanical stroke from the zero length, m");
    cfg.legs.drive_limit_margin_m = t.number(
        "drive_limit_margin_m", 0.0, "the drives' 0x607D this far outside the stroke limits, m");
    const toml::node* node = root["legs"]["max_length_m"].node();
    for (int i = 0; i < model::kLegs; ++i) {
      const double lo = cfg.legs.min_length_m(i), hi = cfg.legs.max_length_m(i);
      if (!(lo > 0.0 && lo < hi)) {
        t.fail("max_length_m", node,
               "leg " + std::to_string(i + 1) + ": need 0 < min_length_m < max_length_m");
      }
      const double z = cfg.legs.zero_length_m(i), stroke = cfg.legs.stroke_m(i);
      if (!(stroke > 0.0) || lo < z || hi > z + stroke) {
        t.fail("stroke_m", root["legs"]["stroke_m"].node(),
               "leg " + std::to_string(i + 1) +
                   ": the limits [min_length_m, max_length_m] must lie inside the mechanical "
                   "stroke [zero_length_m, zero_length_m + stroke_m]");
      }
      const double margin = cfg.legs.drive_limit_margin_m;
      if (!(margin >= 0.0) || lo - margin < z || hi + margin > z + stroke) {
        t.fail("drive_limit_margin_m", root["legs"]["drive_limit_margin_m"].node(),
               "leg " + std::to_string(i + 1) +
                   ": must be >= 0 m and keep the drives' limits [min_length_m - margin, "
                   "max_length_m + margin] inside the mechanical stroke");
      }
      // 0x6064 is an i32 count: the stroke must fit at the configured resolution.
      const double span = std::max(std::abs(lo - cfg.legs.zero_length_m(i)),
                                   std::abs(hi - cfg.legs.zero_length_m(i)));
      if (span / cfg.drive.encoder_resolution_m > 2147483647.0) {
        t.fail("max_length_m", node,
               "leg " + std::to_string(i + 1) +
                   ": the stroke does not fit 0x6064 (i32 counts) at this encoder resolution");
      }
    }
    t.finish();
    // The home pose of the nominal model must lie inside the stroke.
    const model::Model m(cfg.nominal);
    model::KinematicsData kin;
    model::inverseKinematics(m, cfg.nominal.home, kin);
    for (int i = 0; i < model::kLegs; ++i) {
      if (kin.L(i) < cfg.legs.min_length_m(i) || kin.L(i) > cfg.legs.max_length_m(i)) {
        std::ostringstream os;
        os << "leg " << i + 1 << " is " << kin.L(i) << " m long at the home pose of "
           << cfg.nominal_file.string() << ", outside [" << cfg.legs.min_length_m(i) << ", "
           << cfg.legs.max_length_m(i) << "] m";
        const char* key = kin.L(i) < cfg.legs.min_length_m(i) ? "min_length_m" : "max_length_m";
        t.fail(key, root["legs"][key].node(), os.str());
      }
    }
  }
  {
    TableReader t = top.sub("bus");
    cfg.bus.interface = t.string("interface", {}, "SocketCAN interface, e.g. vcan0 or can0");
    const std::string kind = t.string("kind", {"classic", "fd"}, "classic CAN or CAN FD");
    cfg.bus.kind = kind == "fd" ? BusKind::kFd : BusKind::kClassic;
    cfg.bus.nominal_bitrate_bps = static_cast<std::uint32_t>(
        t.integer("nominal_bitrate_bps", 10'000, 1'000'000, "arbitration bitrate, bit/s"));
    cfg.bus.data_bitrate_bps = static_cast<std::uint32_t>(
        t.integer("data_bitrate_bps", 0, 8'000'000, "CAN FD data bitrate, bit/s; 0 for classic"));
    const toml::node* dnode = root["bus"]["data_bitrate_bps"].node();
    if (cfg.bus.kind == BusKind::kFd && cfg.bus.data_bitrate_bps < cfg.bus.nominal_bitrate_bps) {
      t.fail("data_bitrate_bps", dnode, "CAN FD needs a data bitrate >= the nominal bitrate");
    }
    if (cfg.bus.kind == BusKind::kClassic && cfg.bus.data_bitrate_bps != 0) {
      t.fail("data_bitrate_bps", dnode, "must be 0 for classic CAN (kind = \"classic\")");
    }
    const double ceiling = t.number("budget_ceiling_percent", "maximum worst-case bus load, %");
    if (ceiling <= 0.0 || ceiling > 100.0) {
      t.fail("budget_ceiling_percent", root["bus"]["budget_ceiling_percent"].node(),
             "must be in (0, 100] %");
    }
    cfg.bus.budget_ceiling = ceiling / 100.0;
    t.finish();
  }
  {
    TableReader t = top.sub("control");
    cfg.control.rate_hz = t.number("rate_hz", "SYNC rate, Hz");
    if (cfg.control.rate_hz <= 0.0 || cfg.control.rate_hz > 10'000.0) {
      t.fail("rate_hz", root["control"]["rate_hz"].node(), "must be in (0, 10000] Hz");
    }
    cfg.control.observer_omega_rad_s =
        t.number("observer_omega_rad_s", "velocity observer poles, rad/s");
    cfg.control.max_force_rate_N_per_s =
        t.number("max_force_rate_N_per_s", "force rate limit, N/s");
    cfg.control.max_cond_H = t.number("max_cond_H", "largest cond(H) a trajectory may reach");
    for (const char* key : {"observer_omega_rad_s", "max_force_rate_N_per_s", "max_cond_H"}) {
      const double v = *root["control"][key].value<double>();
      if (!(v > 0.0)) t.fail(key, root["control"][key].node(), "must be > 0");
    }
    if (cfg.control.observer_omega_rad_s * (1.0 / cfg.control.rate_hz) > 2.0) {
      t.fail("observer_omega_rad_s", root["control"]["observer_omega_rad_s"].node(),
             "omega_o T must be <= 2 (the observer's poles exp(-omega_o T) would be below 0.14)");
    }
    cfg.control.disturbance_observer_omega_rad_s = t.number(
        "disturbance_observer_omega_rad_s", 0.0, "disturbance observer's pole, rad/s; 0 off");
    if (const double wd = cfg.control.disturbance_observer_omega_rad_s;
        !(wd >= 0.0) || wd >= cfg.control.observer_omega_rad_s)
      t.fail("disturbance_observer_omega_rad_s",
             root["control"]["disturbance_observer_omega_rad_s"].node(),
             "must be in [0, observer_omega_rad_s) rad/s (0: off; slower than the velocity "
             "observer)");
    cfg.control.fk_tolerance_m =
        t.number("fk_tolerance_m", 1e-12, "forward kinematics' leg residual, m");
    if (!(cfg.control.fk_tolerance_m > 0.0) || cfg.control.fk_tolerance_m > 1e-6)
      t.fail("fk_tolerance_m", root["control"]["fk_tolerance_m"].node(), "must be in (0, 1e-6] m");
    cfg.control.error_feedback_quantiser =
        t.string("force_quantiser", "error_feedback", {"error_feedback", "round"},
                 "per-mille rounding of the command") == "error_feedback";
    const std::string loop = t.string("outer_loop", {"pd", "lqr"}, "outer-loop design");
    cfg.control.outer_loop = loop == "pd" ? OuterLoop::kPd : OuterLoop::kLqr;
    {
      TableReader pd = t.sub("pd");
      cfg.control.pd.omega_r_rad_s = pd.number("omega_r_rad_s", "natural frequency, rad/s");
      cfg.control.pd.xi = pd.number("xi", "damping ratio");
      if (cfg.control.pd.omega_r_rad_s <= 0.0) {
        pd.fail("omega_r_rad_s", root["control"]["pd"]["omega_r_rad_s"].node(), "must be > 0");
      }
      if (cfg.control.pd.xi <= 0.0) {
        pd.fail("xi", root["control"]["pd"]["xi"].node(), "must be > 0");
      }
      pd.finish();
    }
    {
      TableReader lqr = t.sub("lqr");
      const Eigen::Vector2d q = lqr.vector<2>("q", "diagonal of Q: position, velocity weights");
      cfg.control.lqr.q_position = q(0);
      cfg.control.lqr.q_velocity = q(1);
      cfg.control.lqr.r = lqr.number("r", "R weight");
      if (q(0) <= 0.0 || q(1) < 0.0) {
        lqr.fail("q", root["control"]["lqr"]["q"].node(),
                 "need q[0] > 0 and q[1] >= 0 (Q positive semidefinite, position observable)");
      }
      if (cfg.control.lqr.r <= 0.0) {
        lqr.fail("r", root["control"]["lqr"]["r"].node(), "must be > 0 (R positive definite)");
      }
      lqr.finish();
    }
    t.finish();
  }
  {
    TableReader t = top.sub("controller");
    ControllerConfig& c = cfg.controller;
    auto ms = [&t](const char* key, std::int64_t lo, const char* what) {
      return static_cast<int>(t.integer(key, lo, 65535, what));
    };
    c.master_heartbeat_ms = ms("master_heartbeat_ms", 1, "master heartbeat period, ms");
    c.drive_heartbeat_ms = ms("drive_heartbeat_ms", 1, "0x1017 of the drives, ms");
    c.drive_consumer_time_ms = ms("drive_consumer_time_ms", 1, "0x1016:1 of the drives, ms");
    c.drive_heartbeat_timeout_ms =
        ms("drive_heartbeat_timeout_ms", 1, "master's consumer of each drive, ms");
    const auto positive = [&](const char* key, const char* what) {
      const double v = t.number(key, what);
      if (!(v > 0.0)) t.fail(key, root["controller"][key].node(), "must be > 0");
      return v;
    };
    c.boot_timeout_s = positive("boot_timeout_s", "boot-up wait, s");
    c.sdo_timeout_s = positive("sdo_timeout_s", "SDO answer wait, s");
    c.drive_response_s = positive("drive_response_s", "drive's SYNC-to-TPDO allowance, s");
    c.enable_timeout_s = positive("enable_timeout_s", "enable sequence limit, s");
    c.stop_timeout_s = positive("stop_timeout_s", "safe stop limit, s");
    c.stop_slowdown_s = positive("stop_slowdown_s", "requested stop's slowdown to rest, s");
    c.return_speed_m_per_s =
        t.number("return_speed_m_per_s", 0.02, "peak leg speed of the way back, m/s");
    if (!(c.return_speed_m_per_s > 0.0 && c.return_speed_m_per_s <= cfg.drive.max_speed_m_per_s))
      t.fail("return_speed_m_per_s", root["controller"]["return_speed_m_per_s"].node(),
             "must be > 0 and at most drive.max_speed_m_per_s");
    c.fifo_priority =
        static_cast<int>(t.integer("fifo_priority", 0, 99, "SCHED_FIFO priority; 0 none"));
    c.cpu = static_cast<int>(t.integer("cpu", -1, 1023, "CPU of the control thread; -1 none"));
    if (c.master_heartbeat_ms >= c.drive_consumer_time_ms) {
      t.fail("master_heartbeat_ms", root["controller"]["master_heartbeat_ms"].node(),
             "must be shorter than drive_consumer_time_ms, or the drives time the master out");
    }
    if (c.drive_heartbeat_ms >= c.drive_heartbeat_timeout_ms) {
      t.fail("drive_heartbeat_ms", root["controller"]["drive_heartbeat_ms"].node(),
             "must be shorter than drive_heartbeat_timeout_ms");
    }
    const double T = 1.0 / cfg.control.rate_hz;
    if (c.drive_response_s >= T) {
      t.fail("drive_response_s", root["controller"]["drive_response_s"].node(),
             "must be shorter than one control period (1 / control.rate_hz)");
    }
    t.finish();
  }
  {
    TableReader t = top.sub("supervisor");
    SupervisorSettings& s = cfg.supervisor;
    s.safe_hold = t.string("reaction", {"quick_stop", "safe_hold"}, "safe reaction") == "safe_hold";
    const auto cycles = [&t](const char* key) {
      return static_cast<int>(t.integer(key, 1, 100000, "consecutive cycles before the reaction"));
    };
    s.missing_tpdo_cycles = cycles("missing_tpdo_cycles");
    s.implausible_position_cycles = cycles("implausible_position_cycles");
    s.stale_position_cycles = cycles("stale_position_cycles");
    s.fk_failure_cycles = cycles("fk_failure_cycles");
    s.heartbeat_lost_cycles = cycles("heartbeat_lost_cycles");
    s.emcy_cycles = cycles("emcy_cycles");
    s.stroke_limit_cycles = cycles("stroke_limit_cycles");
    s.force_limit_cycles = cycles("force_limit_cycles");
    s.drive_nmt_cycles = cycles("drive_nmt_cycles");
    s.foreign_sync_cycles = cycles("foreign_sync_cycles");
    s.conflicting_tpdo_cycles = cycles("conflicting_tpdo_cycles");
    s.drive_disabled_cycles = cycles("drive_disabled_cycles");
    s.bus_down_cycles = cycles("bus_down_cycles");
    s.tx_refused_cycles = cycles("tx_refused_cycles");
    s.max_prediction_error_m = t.number("max_prediction_error_m", "implausibility bound, m");
    s.stale_motion_m = t.number("stale_motion_m", "predicted motion a frozen count contradicts, m");
    s.stale_reference_motion_m =
        t.number("stale_reference_motion_m", "reference motion a frozen count contradicts, m");
    for (const char* key :
         {"max_prediction_error_m", "stale_motion_m", "stale_reference_motion_m"}) {
      const double v = *root["supervisor"][key].value<double>();
      if (!(v > 0.0)) t.fail(key, root["supervisor"][key].node(), "must be > 0");
    }
    s.record_cycles =
        static_cast<int>(t.integer("record_cycles", 1, 1'000'000, "fault record length"));
    t.finish();
  }
  {
    TableReader t = top.sub("plant");
    PlantConfig& p = cfg.plant;
    p.mode = t.string("mode", {"realtime", "lockstep"}, "physics clock") == "lockstep"
                 ? PlantMode::kLockstep
                 : PlantMode::kRealtime;
    p.bus_timing = t.boolean("bus_timing", "true or false: delay drive frames by their bit times");
    p.substep_s = t.number("substep_s", "RK4 substep, s");
    p.contact_substep_s = t.number("contact_substep_s", p.substep_s,
                                   "RK4 substep near contacts, stops and brakes, s");
    p.actuator_time_constant_s = t.number("actuator_time_constant_s", "force lag, s");
    p.sync_timeout_periods = static_cast<int>(
        t.integer("sync_timeout_periods", 0, 1000, "SYNC loss after this many periods; 0 off"));
    p.rpdo_timeout_periods = static_cast<int>(
        t.integer("rpdo_timeout_periods", 0, 1000, "RPDO loss after this many SYNCs; 0 off"));
    p.brake_holding_force_N = t.number("brake_holding_force_N", "holding brake, N; 0 none");
    p.brake_close_delay_s = t.number("brake_close_delay_s", "brake closing time, s");
    p.brake_release_delay_s = t.number("brake_release_delay_s", "brake opening time, s");
    p.end_stop_stiffness_N_per_m =
        t.number("end_stop_stiffness_N_per_m", "mechanical end stop spring, N/m");
    p.end_stop_damping_N_s_per_m =
        t.number("end_stop_damping_N_s_per_m", "mechanical end stop damper, N s/m");
    p.rest_pad_z_m = t.number("rest_pad_z_m", "height of the rest pads under the platform, m");
    const double T = 1.0 / cfg.control.rate_hz;
    if (!(p.substep_s > 0.0) || p.substep_s > T) {
      t.fail("substep_s", root["plant"]["substep_s"].node(),
             "must be in (0, 1/control.rate_hz] s (one cycle holds at least one substep)");
    }
    if (!(p.contact_substep_s > 0.0) || p.contact_substep_s > p.substep_s) {
      t.fail("contact_substep_s", root["plant"]["contact_substep_s"].node(),
             "must be in (0, substep_s] s");
    }
    for (const char* key :
         {"actuator_time_constant_s", "brake_holding_force_N", "brake_close_delay_s",
          "brake_release_delay_s", "end_stop_stiffness_N_per_m", "end_stop_damping_N_s_per_m"}) {
      const double v = *root["plant"][key].value<double>();
      if (!(v >= 0.0)) t.fail(key, root["plant"][key].node(), "must be >= 0");
    }
    {
      // The platform must be above its rest pads at home.
      const model::Model m(cfg.truth);
      model::KinematicsData kin;
      model::inverseKinematics(m, cfg.truth.home, kin);
      for (int i = 0; i < model::kLegs; ++i) {
        const double z =
            (cfg.truth.b[static_cast<std::size_t>(i)] + kin.l[static_cast<std::size_t>(i)])(2);
        if (z <= p.rest_pad_z_m) {
          t.fail("rest_pad_z_m", root["plant"]["rest_pad_z_m"].node(),
                 "platform joint A" + std::to_string(i + 1) + " is at z = " + std::to_string(z) +
                     " m at home, not above the rest pads");
        }
      }
    }
    t.finish();
  }
  top.finish();
  // The table as read: the file, its --set overrides and the defaults of optional keys.
  for (auto& [table, key, value] : defaults) {
    toml::table* at = &root;
    for (std::string_view rest = table; !rest.empty();) {
      const std::size_t dot = rest.find('.');
      at = at->get_as<toml::table>(rest.substr(0, dot));
      rest = dot == std::string_view::npos ? std::string_view{} : rest.substr(dot + 1);
    }
    std::visit([&, &k = key](auto& v) { at->insert(k, v); }, value);
  }
  std::ostringstream toml_text, json_text;
  toml_text << toml::toml_formatter{root};
  json_text << toml::json_formatter{root};
  cfg.resolved_toml = toml_text.str();
  cfg.resolved_json = json_text.str();
  return cfg;
}

namespace {
constexpr std::pair<ScenarioEvent::Kind, const char*> kEventKinds[] = {
    {ScenarioEvent::Kind::kWrench, "wrench"},
    {ScenarioEvent::Kind::kPayload, "payload"},
    {ScenarioEvent::Kind::kMuteHeartbeat, "mute_heartbeat"},
    {ScenarioEvent::Kind::kFreezeEncoder, "freeze_encoder"},
    {ScenarioEvent::Kind::kEncoderJump, "encoder_jump"},
    {ScenarioEvent::Kind::kDropTpdo, "drop_tpdo"},
    {ScenarioEvent::Kind::kDriveFault, "drive_fault"},
    {ScenarioEvent::Kind::kSto, "sto"},
};
}  // namespace

const char* toString(ScenarioEvent::Kind kind) {
  for (const auto& [k, name] : kEventKinds)
    if (k == kind) return name;
  return "?";
}

namespace {
/// Calls fn(reader, table, index) for each table of the array of tables `key` (if present); each
/// reader refuses unknown keys when fn returns.
template <class Fn>
void eachTable(TableReader& top, const char* key, const std::string& file, Fn&& fn) {
  if (!top.has(key)) return;
  const std::string tables = std::string("[[") + key + "]] tables";
  const toml::node& n = top.require(key, tables.c_str());
  const toml::array* arr = top.array(key);
  if (!arr || !arr->is_array_of_tables()) top.fail(key, &n, "expected " + tables);
  for (std::size_t k = 0; k < arr->size(); ++k) {
    const toml::table& tt = *arr->get(k)->as_table();
    TableReader t(tt, std::string(key) + "[" + std::to_string(k) + "]", file);
    fn(t, tt);
    t.finish();
  }
}
}  // namespace

Scenario loadScenario(const std::filesystem::path& file) {
  toml::table root = parseFile(file);
  TableReader top(root, "", file.string());
  Scenario sc;
  sc.file = file;
  eachTable(top, "event", file.string(), [&](TableReader& t, const toml::table& tt) {
    ScenarioEvent e;
    e.line = lineOf(tt);
    e.at_s = t.number("at_s", "plant time of the event since release, s");
    if (e.at_s < 0.0) t.fail("at_s", tt.get("at_s"), "must be >= 0 s");
    const std::string kind = t.string("kind",
                                      {"wrench", "payload", "mute_heartbeat", "freeze_encoder",
                                       "encoder_jump", "drop_tpdo", "drive_fault", "sto"},
                                      "what happens");
    for (const auto& [kk, name] : kEventKinds)
      if (kind == name) e.kind = kk;
    e.duration_s = t.number("duration_s", -1.0, "how long it lasts, s; absent: to the end");
    if (t.has("duration_s") && !(e.duration_s > 0.0))
      t.fail("duration_s", tt.get("duration_s"), "must be > 0 s (omit it for 'until the end')");
    using K = ScenarioEvent::Kind;
    if (e.kind == K::kWrench) {
      e.wrench.head<3>() = t.vector<3>("force_N", "force on the platform, base frame, N");
      if (t.has("moment_N_m"))
        e.wrench.tail<3>() =
            t.vector<3>("moment_N_m", "moment about the platform origin, base frame, N m");
    } else if (e.kind == K::kPayload) {
      e.mass_kg = t.number("mass_kg", "added point mass, kg");
      if (!(e.mass_kg > 0.0)) t.fail("mass_kg", tt.get("mass_kg"), "must be > 0 kg");
      if (t.has("offset_m"))
        e.offset_m = t.vector<3>("offset_m", "position of the mass, platform frame, m");
      if (t.has("duration_s"))
        t.fail("duration_s", tt.get("duration_s"), "a payload stays on: no duration_s");
    } else {
      e.node = static_cast<int>(t.integer("node", 1, 6, "drive node id"));
      if (e.kind == K::kEncoderJump) {
        e.jump_m = t.number("jump_m", "offset of the reported length (0x6064), m");
        if (!(e.jump_m != 0.0 && std::abs(e.jump_m) <= 1.0))
          t.fail("jump_m", tt.get("jump_m"), "must be non-zero and within +-1 m");
      }
      if (e.kind == K::kDriveFault) {
        if (t.has("code"))
          e.code = static_cast<std::uint16_t>(t.integer("code", 1, 0xFFFF, "EMCY error code"));
        if (t.has("duration_s"))
          t.fail("duration_s", tt.get("duration_s"),
                 "a fault stays until the master resets it: no duration_s");
      }
    }
    sc.events.push_back(e);
  });
  top.finish();
  std::stable_sort(sc.events.begin(), sc.events.end(),
                   [](const ScenarioEvent& a, const ScenarioEvent& b) { return a.at_s < b.at_s; });
  return sc;
}

namespace {
constexpr std::pair<FaultRule::Action, const char*> kActions[] = {
    {FaultRule::Action::kDrop, "drop"},           {FaultRule::Action::kDelay, "delay"},
    {FaultRule::Action::kDuplicate, "duplicate"}, {FaultRule::Action::kHold, "hold"},
    {FaultRule::Action::kCorrupt, "corrupt"},     {FaultRule::Action::kTruncate, "truncate"},
    {FaultRule::Action::kFlags, "flags"},         {FaultRule::Action::kInject, "inject"},
    {FaultRule::Action::kReorder, "reorder"},     {FaultRule::Action::kDrift, "drift"}};

/// An array of integers in [lo, hi] of at most `max_len` entries.
std::vector<int> intList(TableReader& t, const toml::table& tt, std::string_view key, int lo,
                         int hi, std::size_t max_len, const char* what) {
  const toml::node& n = t.require(key, what);
  const toml::array* arr = n.as_array();
  if (!arr || arr->size() > max_len)
    t.fail(key, &n, "expected an array of at most " + std::to_string(max_len) + " integers");
  std::vector<int> out;
  for (const auto& e : *arr) {
    const auto v = e.value_exact<std::int64_t>();
    if (!v || *v < lo || *v > hi)
      t.fail(key, tt.get(key),
             "every entry must be an integer in [" + std::to_string(lo) + ", " +
                 std::to_string(hi) + "]");
    out.push_back(static_cast<int>(*v));
  }
  return out;
}
}  // namespace

FaultRules loadFaultRules(const std::filesystem::path& file) {
  toml::table root = parseFile(file);
  TableReader top(root, "", file.string());
  FaultRules fr;
  fr.file = file;
  if (top.has("seed"))
    fr.seed = static_cast<std::uint64_t>(top.integer("seed", 0, INT64_MAX, "random seed"));
  if (top.has("bus_bitrate_bps"))
    fr.bus_bitrate_bps = static_cast<std::uint32_t>(
        top.integer("bus_bitrate_bps", 10'000, 1'000'000, "the modelled bus's bitrate, bit/s"));
  if (top.has("bus_data_bitrate_bps")) {
    if (fr.bus_bitrate_bps == 0)
      top.fail("bus_data_bitrate_bps", root.get("bus_data_bitrate_bps"),
               "needs bus_bitrate_bps (the modelled bus)");
    fr.bus_data_bitrate_bps = static_cast<std::uint32_t>(top.integer(
        "bus_data_bitrate_bps", 10'000, 8'000'000, "the modelled bus's FD data bitrate, bit/s"));
  }
  eachTable(top, "rule", file.string(), [&](TableReader& t, const toml::table& tt) {
    FaultRule r;
    r.line = lineOf(tt);
    if (t.has("name")) r.name = t.string("name", {}, "a label for the report");
    const std::string dir = t.string("direction", {"to_plant", "to_controller", "both"},
                                     "which way the matched frames travel");
    r.direction = dir == "to_plant"        ? FaultRule::Direction::kToPlant
                  : dir == "to_controller" ? FaultRule::Direction::kToController
                                           : FaultRule::Direction::kBoth;
    const std::string action = t.string("action",
                                        {"drop", "delay", "duplicate", "hold", "corrupt",
                                         "truncate", "flags", "inject", "reorder", "drift"},
                                        "what is done");
    for (const auto& [a, nm] : kActions)
      if (action == nm) r.action = a;
    using A = FaultRule::Action;
    if (r.action != A::kInject) {
      if (t.has("cob_id") == t.has("cob_ids"))
        t.fail(t.has("cob_id") ? "cob_ids" : "cob_id", nullptr,
               "give exactly one of cob_id (one COB-ID) or cob_ids ([first, last])");
      if (t.has("cob_id")) {
        r.id_lo = r.id_hi = static_cast<std::uint32_t>(t.integer("cob_id", 0, 0x7FF, "COB-ID"));
      } else {
        const auto ids = intList(t, tt, "cob_ids", 0, 0x7FF, 2, "[first, last] COB-IDs");
        if (ids.size() != 2 || ids[0] > ids[1])
          t.fail("cob_ids", tt.get("cob_ids"), "expected [first, last] with first <= last");
        r.id_lo = static_cast<std::uint32_t>(ids[0]);
        r.id_hi = static_cast<std::uint32_t>(ids[1]);
      }
    }
    if (t.has("from_sync"))
      r.from_sync = t.integer("from_sync", 0, INT64_MAX, "first SYNC (counted by the bridge)");
    if (t.has("until_sync")) {
      r.until_sync = t.integer("until_sync", 1, INT64_MAX, "end SYNC (excluded)");
      if (r.until_sync <= r.from_sync)
        t.fail("until_sync", tt.get("until_sync"), "must be after from_sync");
    }
    r.probability = t.number("probability", 1.0, "chance per matching frame");
    if (!(r.probability > 0.0 && r.probability <= 1.0))
      t.fail("probability", tt.get("probability"), "must be in (0, 1]");
    switch (r.action) {
      case A::kDelay: r.delay_us = t.integer("delay_us", 1, 10'000'000, "added latency, us"); break;
      case A::kCorrupt:
        r.bytes = intList(t, tt, "bytes", 0, 63, 64, "byte offsets to corrupt");
        r.xor_mask = intList(t, tt, "xor", 0, 255, 64, "xor masks, one per byte");
        if (r.bytes.empty() || r.bytes.size() != r.xor_mask.size())
          t.fail("xor", tt.get("xor"), "one mask per entry of bytes (and at least one)");
        break;
      case A::kTruncate:
        r.dlc = static_cast<int>(t.integer("dlc", 0, 63, "the new length, bytes"));
        break;
      case A::kDrift:
        r.drift_byte = static_cast<int>(
            t.integer("byte", 0, 60, "first byte of the little-endian 32-bit field"));
        r.drift_counts_per_sync = t.integer("counts_per_sync", -(INT64_C(1) << 24),
                                            INT64_C(1) << 24, "added at each SYNC, counts");
        if (r.drift_counts_per_sync == 0)
          t.fail("counts_per_sync", tt.get("counts_per_sync"), "must not be 0 (no drift)");
        if (t.has("ramp_syncs"))
          r.drift_ramp_syncs = t.integer("ramp_syncs", 1, INT64_MAX, "SYNCs the offset grows for");
        break;
      case A::kFlags: {
        const std::string f = t.string("flags", {"rtr", "extended", "fd"}, "the flag to set");
        r.rtr = f == "rtr";
        r.extended = f == "extended";
        r.fd = f == "fd";
        break;
      }
      case A::kReorder:
        if (t.has("max_hold_us"))
          r.max_hold_us =
              t.integer("max_hold_us", 1, 10'000'000, "longest wait for the next frame, us");
        break;
      case A::kInject:
        if (t.has("error")) r.inject_error = t.boolean("error", "an error frame");
        r.inject_id = static_cast<std::uint32_t>(
            r.inject_error ? t.integer("id", 1, 0x1FFFFFFF, "the error frame's class bits")
                           : t.integer("id", 0, 0x7FF, "the frame's COB-ID"));
        r.inject_data = intList(t, tt, "data", 0, 255, 8, "the frame's bytes");
        if (t.has("full_rate"))
          r.full_rate = t.boolean("full_rate", "a frame at every arbitration");
        if (r.full_rate) {
          if (fr.bus_bitrate_bps == 0)
            t.fail("full_rate", tt.get("full_rate"),
                   "needs bus_bitrate_bps: only a modelled bus has arbitrations to win");
          if (r.inject_error)
            t.fail("full_rate", tt.get("full_rate"), "error frames are not sent on the bus");
          if (t.has("rate_hz"))
            t.fail("rate_hz", tt.get("rate_hz"), "give rate_hz or full_rate = true, not both");
        } else {
          r.rate_hz = t.number("rate_hz", "frames per second");
          if (!(r.rate_hz > 0.0 && r.rate_hz <= 20000.0))
            t.fail("rate_hz", tt.get("rate_hz"), "must be in (0, 20000] Hz");
        }
        if (r.direction == FaultRule::Direction::kBoth)
          t.fail("direction", tt.get("direction"),
                 "an injection goes one way: to_plant or "
                 "to_controller");
        break;
      default: break;
    }
    fr.rules.push_back(r);
  });
  top.finish();
  return fr;
}

const char* toString(FaultRule::Action action) {
  for (const auto& [a, n] : kActions)
    if (a == action) return n;
  return "?";
}

const char* toString(BusKind kind) {
  return kind == BusKind::kFd ? "fd" : "classic";
}
const char* toString(OuterLoop loop) {
  return loop == OuterLoop::kPd ? "pd" : "lqr";
}
const char* toString(PlantMode mode) {
  return mode == PlantMode::kLockstep ? "lockstep" : "realtime";
}

std::filesystem::path shippedConfigFile(const std::filesystem::path& name) {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto installed = exe.parent_path().parent_path() / "share/stewart_hil/config" / name;
    if (std::filesystem::is_regular_file(installed, ec)) return installed;
  }
  return std::filesystem::path(STEWART_CONFIG_SOURCE_DIR) / name;
}

}  // namespace stewart::config
