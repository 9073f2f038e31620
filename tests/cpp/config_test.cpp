// Unit tests of stewart::config: the shipped files load; broken, incomplete, unknown and
// non-physical input is refused with the key, the value and the reason.
#include <gtest/gtest.h>

#include <fstream>

#include "test_util.hpp"

namespace stewart::test {
namespace {

namespace fs = std::filesystem;
using config::ConfigError;

const fs::path kConfigDir = STEWART_CONFIG_DIR;

class ConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("stewart-config-test-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::string read(const fs::path& p) {
    std::ifstream in(p);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  /// `text` with the first `from` replaced by `to`; `from` must occur.
  static std::string replaced(std::string text, const std::string& from, const std::string& to) {
    const auto pos = text.find(from);
    EXPECT_NE(pos, std::string::npos) << from;
    if (pos != std::string::npos) text.replace(pos, from.size(), to);
    return text;
  }
  /// The shipped paper.toml with the first `from` replaced by `to`.
  fs::path paperWith(const std::string& from, const std::string& to) {
    return write("paper.toml", replaced(read(kConfigDir / "paper.toml"), from, to));
  }
  fs::path write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  ConfigError refusal(const fs::path& file, bool rig = false) {
    try {
      if (rig) {
        config::loadRigConfig(file);
      } else {
        config::loadParameters(file);
      }
    } catch (const ConfigError& e) {
      return e;
    }
    ADD_FAILURE() << file << " was accepted";
    return ConfigError("", 0, "", "", "");
  }
  fs::path dir_;
};

TEST_F(ConfigTest, ShippedFilesLoadWithoutWarnings) {
  const auto p = config::loadParameters(kConfigDir / "paper.toml");
  EXPECT_TRUE(p.warnings.empty());
  EXPECT_DOUBLE_EQ(p.params.m_p, 40.0);
  EXPECT_DOUBLE_EQ(p.params.a[3].x(), -0.2);
  EXPECT_DOUBLE_EQ(p.params.b[4].z(), -0.05);
  EXPECT_DOUBLE_EQ(p.params.home(2), 0.395);
  const auto rig = config::loadRigConfig(kConfigDir / "rig.toml");
  EXPECT_DOUBLE_EQ(rig.control.rate_hz, 500.0);
  EXPECT_EQ(rig.control.outer_loop, config::OuterLoop::kLqr);
  EXPECT_DOUBLE_EQ(rig.drive.encoder_resolution_m, 1e-7);
  EXPECT_DOUBLE_EQ(rig.drive.maxForceN(), 1500.0);
  EXPECT_EQ(rig.bus.kind, config::BusKind::kClassic);
  EXPECT_DOUBLE_EQ(rig.bus.budget_ceiling, 0.70);
  EXPECT_DOUBLE_EQ(rig.control.lqr.q_position, 160000.0);
}

TEST_F(ConfigTest, NonPositiveDefiniteInertiaIsRefused) {
  const auto e = refusal(paperWith("[1.02, 0.02, 0.0]", "[-1.02, 0.02, 0.0]"));
  EXPECT_EQ(e.key(), "platform.inertia_kg_m2");
  EXPECT_NE(e.value().find("-1.02"), std::string::npos);
  EXPECT_NE(e.reason().find("not positive definite"), std::string::npos);
  EXPECT_NE(std::string(e.what()).find("platform.inertia_kg_m2"), std::string::npos);
  EXPECT_GT(e.line(), 0);
}

TEST_F(ConfigTest, MissingKeyIsRefused) {
  const auto e = refusal(paperWith("mass_kg = 40.0", ""));
  EXPECT_EQ(e.key(), "platform.mass_kg");
  EXPECT_NE(e.reason().find("missing"), std::string::npos);
  EXPECT_NE(e.reason().find("kg"), std::string::npos);
}

TEST_F(ConfigTest, UnknownKeyIsRefused) {
  const auto e = refusal(paperWith("mass_kg = 40.0", "mass_kg = 40.0\nmas_kg = 41.0"));
  EXPECT_EQ(e.key(), "platform.mas_kg");
  EXPECT_EQ(e.value(), "41");
  EXPECT_NE(e.reason().find("unknown key"), std::string::npos);
}

TEST_F(ConfigTest, NonPhysicalAndMistypedValuesAreRefused) {
  auto e = refusal(paperWith("lower_mass_kg = 3.0", "lower_mass_kg = -3.0"));
  EXPECT_EQ(e.key(), "leg.lower_mass_kg");
  EXPECT_EQ(e.value(), "-3");
  EXPECT_NE(e.reason().find("> 0"), std::string::npos);
  e = refusal(paperWith("lower_mass_kg = 3.0", "lower_mass_kg = \"three\""));
  EXPECT_EQ(e.key(), "leg.lower_mass_kg");
  EXPECT_NE(e.reason().find("expected a number"), std::string::npos);
  e = refusal(paperWith("cog_m = [0.04, 0.03, -0.06]", "cog_m = [0.04, 0.03]"));
  EXPECT_EQ(e.key(), "platform.cog_m");
  EXPECT_NE(e.reason().find("array of 3"), std::string::npos);
}

TEST_F(ConfigTest, TriangleInequalityBreachIsAWarningNotAnError) {
  const auto f = paperWith("[0.0, 0.0, 2.21]", "[0.0, 0.0, 3.5]");
  const auto p = config::loadParameters(f);
  ASSERT_EQ(p.warnings.size(), 1u);
  EXPECT_NE(p.warnings[0].find("platform.inertia_kg_m2"), std::string::npos);
  EXPECT_NE(p.warnings[0].find("triangle inequality"), std::string::npos);
}

TEST_F(ConfigTest, BrokenSyntaxAndMissingFileAreRefused) {
  auto e = refusal(write("broken.toml", "[platform\nmass_kg = 4"));
  EXPECT_EQ(e.key(), "(syntax)");
  EXPECT_EQ(e.line(), 1);
  e = refusal(dir_ / "nope.toml");
  EXPECT_NE(e.reason().find("no such file"), std::string::npos);
}

TEST_F(ConfigTest, RigRefusesAHomePoseOutsideTheStrokeAndBadEnums) {
  fs::copy_file(kConfigDir / "paper.toml", dir_ / "paper.toml");
  const std::string rig = read(kConfigDir / "rig.toml");
  auto e = refusal(
      write("short.toml", replaced(rig, "max_length_m = [0.84", "max_length_m = [0.60")), true);
  EXPECT_EQ(e.key(), "legs.max_length_m");
  EXPECT_NE(e.reason().find("leg 1 is 0.612"), std::string::npos) << e.what();
  e = refusal(write("enum.toml", replaced(rig, "outer_loop = \"lqr\"", "outer_loop = \"pid\"")),
              true);
  EXPECT_EQ(e.key(), "control.outer_loop");
  EXPECT_EQ(e.value(), "\"pid\"");
  e = refusal(write("fd.toml", replaced(rig, "kind = \"classic\"", "kind = \"fd\"")), true);
  EXPECT_EQ(e.key(), "bus.data_bitrate_bps");
  e = refusal(write("extra.toml", replaced(rig, "substep_s =", "substeps = 20\nsubstep_s =")),
              true);
  EXPECT_EQ(e.key(), "plant.substeps");
  EXPECT_NE(e.reason().find("unknown key"), std::string::npos);
  e = refusal(write("mode.toml", replaced(rig, "mode = \"realtime\"", "mode = \"fast\"")), true);
  EXPECT_EQ(e.key(), "plant.mode");
  e = refusal(write("sub.toml", replaced(rig, "\nsubstep_s = 7.0e-4", "\nsubstep_s = 0.01")), true);
  EXPECT_EQ(e.key(), "plant.substep_s");
  EXPECT_NE(e.reason().find("1/control.rate_hz"), std::string::npos) << e.what();
  e = refusal(write("contact.toml",
                    replaced(rig, "contact_substep_s = 1.0e-4", "contact_substep_s = 1e-3")),
              true);
  EXPECT_EQ(e.key(), "plant.contact_substep_s");
  EXPECT_NE(e.reason().find("(0, substep_s]"), std::string::npos) << e.what();
  e = refusal(write("stroke.toml", replaced(rig, "stroke_m = [0.5,", "stroke_m = [0.4,")), true);
  EXPECT_EQ(e.key(), "legs.stroke_m");
  e = refusal(write("pads.toml", replaced(rig, "rest_pad_z_m = 0.2", "rest_pad_z_m = 0.35")), true);
  EXPECT_EQ(e.key(), "plant.rest_pad_z_m");
  EXPECT_NE(e.reason().find("not above the rest pads"), std::string::npos) << e.what();
}

TEST_F(ConfigTest, ControllerAndSupervisorSectionsAreLoadedAndChecked) {
  fs::copy_file(kConfigDir / "paper.toml", dir_ / "paper.toml");
  const std::string rig = read(kConfigDir / "rig.toml");
  const config::RigConfig ok = config::loadRigConfig(write("ok.toml", rig));
  EXPECT_EQ(ok.controller.drive_heartbeat_timeout_ms, 250);
  EXPECT_EQ(ok.controller.drive_response_s, 0.00025);
  EXPECT_EQ(ok.supervisor.missing_tpdo_cycles, 2);
  EXPECT_FALSE(ok.supervisor.safe_hold);
  // The master's heartbeat must come more often than the drives' timeout on it.
  auto e = refusal(
      write("hb.toml", replaced(rig, "master_heartbeat_ms = 100", "master_heartbeat_ms = 200")),
      true);
  EXPECT_EQ(e.key(), "controller.master_heartbeat_ms");
  e = refusal(
      write("resp.toml", replaced(rig, "drive_response_s = 0.00025", "drive_response_s = 0.002")),
      true);
  EXPECT_EQ(e.key(), "controller.drive_response_s");
  EXPECT_NE(e.reason().find("one control period"), std::string::npos) << e.what();
  e = refusal(
      write("react.toml", replaced(rig, "reaction = \"quick_stop\"", "reaction = \"stop\"")), true);
  EXPECT_EQ(e.key(), "supervisor.reaction");
  e = refusal(
      write("cyc.toml", replaced(rig, "missing_tpdo_cycles = 2", "missing_tpdo_cycles = 0")), true);
  EXPECT_EQ(e.key(), "supervisor.missing_tpdo_cycles");
}

TEST_F(ConfigTest, ScenarioEventsAreParsedSortedAndCheckedWithTheirLines) {
  const auto sc = config::loadScenario(write("sc.toml", R"([[event]]
at_s = 1.0
kind = "payload"
mass_kg = 2.0
[[event]]
at_s = 0.5
kind = "wrench"
force_N = [0, 0, 5]
duration_s = 0.2
[[event]]
at_s = 0.7
kind = "drive_fault"
node = 3
code = 0x2310
)"));
  ASSERT_EQ(sc.events.size(), 3u);
  EXPECT_EQ(sc.events[0].kind, config::ScenarioEvent::Kind::kWrench);
  EXPECT_DOUBLE_EQ(sc.events[0].wrench(2), 5.0);
  EXPECT_DOUBLE_EQ(sc.events[0].duration_s, 0.2);
  EXPECT_EQ(sc.events[1].code, 0x2310);
  EXPECT_EQ(sc.events[1].node, 3);
  EXPECT_DOUBLE_EQ(sc.events[2].mass_kg, 2.0);
  EXPECT_LT(sc.events[2].duration_s, 0.0) << "a payload stays";
  auto refuse = [&](const std::string& name, const std::string& text) {
    try {
      config::loadScenario(write(name, text));
    } catch (const ConfigError& e) {
      return e;
    }
    ADD_FAILURE() << name << " was accepted";
    return ConfigError("", 0, "", "", "");
  };
  auto e = refuse("kind.toml", "[[event]]\nat_s = 1.0\nkind = \"explode\"\n");
  EXPECT_EQ(e.key(), "event[0].kind");
  EXPECT_EQ(e.line(), 3);
  e = refuse("node.toml", "[[event]]\nat_s = 1.0\nkind = \"drop_tpdo\"\nnode = 7\n");
  EXPECT_EQ(e.key(), "event[0].node");
  EXPECT_NE(e.reason().find("[1, 6]"), std::string::npos) << e.what();
  e = refuse("at.toml", "[[event]]\nkind = \"drop_tpdo\"\nnode = 1\n");
  EXPECT_EQ(e.key(), "event[0].at_s");
  EXPECT_NE(e.reason().find("missing"), std::string::npos);
  e = refuse("typo.toml", "[[event]]\nat_s = 1\nkind = \"wrench\"\nforce = [0, 0, 5]\n");
  EXPECT_EQ(e.key(), "event[0].force_N");
  e = refuse("top.toml", "[events]\nx = 1\n");
  EXPECT_EQ(e.key(), "events");
}

}  // namespace
}  // namespace stewart::test

namespace stewart::test {
namespace {

TEST(ShippedScenarios, EveryFileUnderConfigScenariosLoads) {
  int n = 0;
  for (const auto& e :
       std::filesystem::directory_iterator(std::string(STEWART_CONFIG_DIR) + "/scenarios")) {
    const auto sc = config::loadScenario(e.path());
    EXPECT_FALSE(sc.events.empty()) << e.path();
    ++n;
  }
  EXPECT_GE(n, 2);
}

}  // namespace
}  // namespace stewart::test

namespace stewart::test {
namespace {

const fs::path kRig = fs::path(STEWART_CONFIG_DIR) / "rig.toml";

config::ConfigError overrideRefusal(const std::vector<std::string>& sets) {
  try {
    config::loadRigConfig(kRig, config::parseOverrides(sets));
  } catch (const config::ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "accepted";
  return config::ConfigError("", 0, "", "", "");
}

TEST(RigOverrides, AValueIsTakenAsTheFilesOwnAndShowsInTheResolvedView) {
  const config::RigConfig r = config::loadRigConfig(
      kRig, config::parseOverrides({"control.rate_hz=250", "bus.interface=can0",
                                    "control.pd.omega_r_rad_s=30", "legs.drive_limit_margin_m=0"}));
  EXPECT_EQ(r.control.rate_hz, 250.0);
  EXPECT_EQ(r.bus.interface, "can0");  // a bare word is the string it spells
  EXPECT_EQ(r.control.pd.omega_r_rad_s, 30.0);
  EXPECT_EQ(r.legs.drive_limit_margin_m, 0.0);
  EXPECT_NE(r.resolved_toml.find("rate_hz = 250"), std::string::npos) << r.resolved_toml;
  EXPECT_NE(r.resolved_toml.find("interface = 'can0'"), std::string::npos);
  // The defaults of optional keys the shipped file leaves out are in the resolved view.
  const config::RigConfig d = config::loadRigConfig(kRig);
  EXPECT_NE(d.resolved_json.find("\"fk_tolerance_m\""), std::string::npos);
}

TEST(RigOverrides, AValueIsValidatedAsTheFilesOwnAndNamedAsAnOverride) {
  auto e = overrideRefusal({"control.rate_hz=100000"});
  EXPECT_EQ(e.key(), "control.rate_hz");
  EXPECT_NE(e.file().find("(--set)"), std::string::npos) << e.what();
  EXPECT_EQ(e.line(), 0);
  e = overrideRefusal({"control.rate_Hz=5"});
  EXPECT_NE(e.reason().find("unknown key"), std::string::npos) << e.what();
  e = overrideRefusal({"bus.kind=fdx"});
  EXPECT_NE(e.reason().find("must be one of"), std::string::npos) << e.what();
  e = overrideRefusal({"control.rate_hz.x=5"});
  EXPECT_NE(e.reason().find("is a value, not a table"), std::string::npos) << e.what();
  EXPECT_THROW(config::parseOverride("rate_hz=5"), config::ConfigError);        // no section
  EXPECT_THROW(config::parseOverride("control.rate_hz"), config::ConfigError);  // no value
}

}  // namespace
}  // namespace stewart::test
