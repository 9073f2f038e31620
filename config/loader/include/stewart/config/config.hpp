// The rig configuration: one TOML schema for the whole rig (docs/config.md), parsed once at the
// edge into typed structs. A broken, incomplete or non-physical file is refused with a ConfigError.
#pragma once

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "stewart/model/parameters.hpp"

namespace stewart::config {

/// Refusal of a configuration file: names the file (and line), the key, the value and the reason.
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string file, int line, std::string key, std::string value, std::string reason);
  const std::string& file() const { return file_; }
  int line() const { return line_; }  ///< 0 when unknown
  const std::string& key() const { return key_; }
  const std::string& value() const { return value_; }
  const std::string& reason() const { return reason_; }

 private:
  std::string file_, key_, value_, reason_;
  int line_;
};

/// A model parameter file (such as config/paper.toml) with the warnings its checks raised.
struct LoadedParameters {
  model::Parameters params;
  std::vector<std::string> warnings;  ///< e.g. a triangle-inequality breach, with the key
};

/// Loads and checks a model parameter file. Throws ConfigError.
LoadedParameters loadParameters(const std::filesystem::path& file);

struct LegConfig {
  model::Vec6 zero_length_m;  ///< leg length at encoder count 0 [m]
  model::Vec6 min_length_m;   ///< stroke limit, shortest allowed leg length [m]
  model::Vec6 max_length_m;   ///< stroke limit, longest allowed leg length [m]
  model::Vec6 stroke_m;       ///< mechanical stroke: end stops at zero and zero + stroke [m]
  /// The drives' software position limits (0x607D) this far outside [min, max], toward the end
  /// stops: the band from which a stop that overshot a stroke limit is brought back under
  /// control (Controller::resetFaults); 0: the drives' limits are the stroke limits [m]
  double drive_limit_margin_m = 0.0;
};

struct DriveConfig {
  double encoder_resolution_m = 1e-7;              ///< one position increment of 0x6064 [m]
  double rated_force_N = 0;                        ///< 0x6076 (sent in mN) [N]
  std::uint16_t max_force_per_mille = 0;           ///< 0x6072, per-mille of the rated force
  double quick_stop_deceleration_m_per_s2 = 20.0;  ///< 0x6085 (sent in increments/s^2) [m/s^2]
  double max_speed_m_per_s = 0.5;  ///< the actuator's rated leg speed (0x6080 as m/s) [m/s]
  /// The drive's force loop as a first-order lag (data sheet) as the controller models it [s];
  /// 0: not modelled. The plant's own is plant.actuator_time_constant_s.
  double force_time_constant_s = 5e-4;
  double maxForceN() const { return rated_force_N * max_force_per_mille / 1000.0; }
};

enum class BusKind { kClassic, kFd };

struct BusConfig {
  std::string interface = "vcan0";
  BusKind kind = BusKind::kClassic;
  std::uint32_t nominal_bitrate_bps = 1'000'000;  ///< arbitration (and classic data) bitrate
  std::uint32_t data_bitrate_bps = 0;             ///< CAN FD data phase bitrate, 0 for classic
  double budget_ceiling = 0.70;                   ///< maximum worst-case bus load, fraction
};

enum class OuterLoop { kPd, kLqr };

struct PdDesign {
  double omega_r_rad_s = 35.0;  ///< closed-loop natural frequency [rad/s]
  double xi = 1.0;              ///< damping ratio [-]
};

struct LqrDesign {
  double q_position = 160000.0;  ///< Q weight on the leg-length error [1/m^2 units of the design]
  double q_velocity = 253.0;     ///< Q weight on the leg-velocity error
  double r = 0.1;                ///< R weight on the outer-loop acceleration
};

struct ControlConfig {
  double rate_hz = 500.0;               ///< SYNC rate [Hz]
  double observer_omega_rad_s = 200.0;  ///< velocity observer error poles at exp(-omega T)
  /// The disturbance observer's error pole at exp(-omega T) [rad/s]; 0: off
  double disturbance_observer_omega_rad_s = 0.0;
  double max_force_rate_N_per_s = 2e5;  ///< rate limit of each commanded force [N/s]
  double max_cond_H = 200.0;            ///< trajectories with a worse-conditioned H are refused
  /// Per-mille rounding with error feedback (the residual carried to the next cycle) or plain.
  bool error_feedback_quantiser = true;
  double fk_tolerance_m = 1e-12;  ///< forward kinematics stops below this leg residual [m]
  OuterLoop outer_loop = OuterLoop::kLqr;
  PdDesign pd;
  LqrDesign lqr;
};

enum class PlantMode { kRealtime, kLockstep };

/// The plant simulator (plant_sim): physics substeps, actuator and end-stop models, and the
/// emulated drives' timeouts and quick stop.
struct PlantConfig {
  PlantMode mode = PlantMode::kRealtime;
  bool bus_timing = false;  ///< delay drive frames by their bit times
  double substep_s = 5e-4;  ///< RK4 substep of smooth motion [s]
  /// RK4 substep while a quick stop ramp, a brake, an end stop or a rest pad acts or is within
  /// reach of the next substep (non-smooth forces) [s]; the file's default is substep_s
  double contact_substep_s = 1e-4;
  double actuator_time_constant_s = 5e-4;   ///< first-order force lag [s]; 0 = none
  int sync_timeout_periods = 3;             ///< SYNC loss after this many 0x1006 periods
  int rpdo_timeout_periods = 3;             ///< RPDO loss after this many SYNCs without one
  double brake_holding_force_N = 1500.0;    ///< holding brake's static force; 0 = no brakes [N]
  double brake_close_delay_s = 0.02;        ///< from the close command until the brake holds [s]
  double brake_release_delay_s = 0.03;      ///< from the open command until the brake is open [s]
  double end_stop_stiffness_N_per_m = 1e6;  ///< mechanical end stop spring [N/m]
  double end_stop_damping_N_s_per_m = 5000.0;  ///< mechanical end stop damper [N s/m]
  double rest_pad_z_m =
      0.2;  ///< height of the base's rest pads: platform joints A_i stop there [m]
};

/// The controller process (firmware): the CANopen master's timing objects, the drives' response
/// allowance behind the TPDO deadline, and the real-time set-up.
struct ControllerConfig {
  int master_heartbeat_ms = 100;         ///< the master's own heartbeat (0x77F) period [ms]
  int drive_heartbeat_ms = 100;          ///< 0x1017 written to every drive [ms]
  int drive_consumer_time_ms = 200;      ///< 0x1016:1 written to every drive (master loss) [ms]
  int drive_heartbeat_timeout_ms = 250;  ///< the master's consumer of each drive [ms]
  double boot_timeout_s = 3.0;           ///< all boot-ups within this after NMT reset [s]
  double sdo_timeout_s = 0.5;            ///< each SDO answer within this [s]
  double drive_response_s = 250e-6;      ///< a drive's SYNC-to-TPDO response allowance [s]
  double enable_timeout_s = 1.0;         ///< all six enabled within this after NMT start [s]
  double stop_timeout_s = 1.0;           ///< safe stop: all six disabled within this [s]
  double stop_slowdown_s = 0.1;          ///< a requested stop slows the reference over this [s]
  double return_speed_m_per_s = 0.02;    ///< peak leg speed of the way back into the limits [m/s]
  int fifo_priority = 80;                ///< SCHED_FIFO priority when permitted; 0: none
  int cpu = -1;                          ///< pin the control thread to this CPU; -1: no
};

/// The supervisor: consecutive faulty cycles per fault kind before the safe reaction.
struct SupervisorSettings {
  bool safe_hold = false;  ///< reaction: false = quick stop, true = safe hold where possible
  int missing_tpdo_cycles = 2, implausible_position_cycles = 2, stale_position_cycles = 10;
  int fk_failure_cycles = 1, heartbeat_lost_cycles = 1, emcy_cycles = 1;
  int stroke_limit_cycles = 1, force_limit_cycles = 25;
  int drive_nmt_cycles = 1, foreign_sync_cycles = 1, conflicting_tpdo_cycles = 2;
  int drive_disabled_cycles = 1, bus_down_cycles = 1, tx_refused_cycles = 2;
  double max_prediction_error_m = 1e-3;    ///< |L - L_predicted| beyond this is implausible [m]
  double stale_motion_m = 1e-6;            ///< predicted motion a frozen count contradicts [m]
  double stale_reference_motion_m = 1e-6;  ///< reference motion a frozen count contradicts [m]
  int record_cycles = 500;                 ///< fault record length [cycles]
};

/// The whole rig: the controller's nominal model and the plant's true one, legs, drives, bus,
/// rate and outer-loop design values.
struct RigConfig {
  std::filesystem::path file;          ///< the rig file this came from
  std::filesystem::path nominal_file;  ///< controller's parameter file
  std::filesystem::path true_file;     ///< plant's parameter file
  model::Parameters nominal;
  model::Parameters truth;
  LegConfig legs;
  DriveConfig drive;
  BusConfig bus;
  ControlConfig control;
  ControllerConfig controller;
  SupervisorSettings supervisor;
  PlantConfig plant;
  std::vector<std::string> warnings;
  /// The rig file as the loader read it: its values, the --set overrides and the defaults of
  /// the optional keys, as TOML and as JSON (`stewart-model rig --set ... --write FILE`).
  std::string resolved_toml, resolved_json;
};

/// One `--set section.key=value` of a tool's command line: `value` is TOML ("250", "[1, 2]",
/// "\"can0\"") or a bare word, taken as the string it spells.
struct Override {
  std::string key;    ///< dotted path in the rig file, e.g. "control.rate_hz"
  std::string value;  ///< its TOML text
};
/// "section.key=value" as an Override; ConfigError naming the text when it is not one.
Override parseOverride(const std::string& text);
std::vector<Override> parseOverrides(const std::vector<std::string>& texts);

/// Loads a rig file and the two parameter files it names (paths relative to the rig file), with
/// `overrides` put in before anything is read, so that they are validated as the file's own
/// values (an error names the key and "(--set)"). Throws ConfigError.
RigConfig loadRigConfig(const std::filesystem::path& file,
                        const std::vector<Override>& overrides = {});

/// A rig file shipped with the project (`rig.toml`, `paper.toml`, `scenarios/...`): in an
/// installed prefix <prefix>/share/stewart_hil/config/NAME next to the running executable's
/// <prefix>/bin, else the source tree's config/ this library was built from.
std::filesystem::path shippedConfigFile(const std::filesystem::path& name);

/// One timed event of a plant scenario (docs/plant.md). Times are plant (physics) time [s]
/// since the platform was released (all six drives enabled).
struct ScenarioEvent {
  enum class Kind {
    kWrench,         ///< external wrench on the platform (force [N], moment about the origin [N m])
    kPayload,        ///< a point mass added to the platform
    kMuteHeartbeat,  ///< a drive stops producing heartbeats
    kFreezeEncoder,  ///< a drive's position actual value stops changing
    kEncoderJump,    ///< a drive's position actual value reported off by `jump_m`
    kDropTpdo,       ///< a drive stops sending its TPDOs
    kDriveFault,     ///< a drive raises a fault (EMCY with `code`, fault reaction)
    kSto,            ///< safe torque off: a drive's power stage off, no fault, no EMCY
  };
  Kind kind = Kind::kWrench;
  double at_s = 0;                             ///< [s]
  double duration_s = -1;                      ///< [s]; < 0: until the end of the run
  int node = 0;                                ///< 1..6 for the node events
  model::Vec6 wrench = model::Vec6::Zero();    ///< kWrench: [N, N m], base frame
  double mass_kg = 0;                          ///< kPayload
  model::Vec3 offset_m = model::Vec3::Zero();  ///< kPayload: position, platform frame [m]
  std::uint16_t code = 0x5000;                 ///< kDriveFault: EMCY error code
  double jump_m = 0;                           ///< kEncoderJump: offset of 0x6064 [m]
  int line = 0;                                ///< line in the scenario file
};

struct Scenario {
  std::filesystem::path file;
  std::vector<ScenarioEvent> events;  ///< sorted by at_s
};

/// Loads a scenario file (TOML, [[event]] tables). Throws ConfigError.
Scenario loadScenario(const std::filesystem::path& file);
const char* toString(ScenarioEvent::Kind kind);

/// One rule of stewart-faultbridge (docs/fault-bridge.md): which frames, when, and what is done.
struct FaultRule {
  enum class Direction { kToPlant, kToController, kBoth };
  enum class Action {
    kDrop,
    kDelay,
    kDuplicate,
    kHold,
    kCorrupt,
    kTruncate,
    kFlags,
    kInject,
    kReorder,
    kDrift,
  };
  std::string name;
  Direction direction = Direction::kBoth;
  std::uint32_t id_lo = 0, id_hi = 0x7FF;  ///< COB-ID range matched (inclusive)
  std::int64_t from_sync = 0;              ///< active from this SYNC seen by the bridge on
  std::int64_t until_sync = -1;            ///< up to (excluding) this one; < 0: to the end
  Action action = Action::kDrop;
  double probability = 1.0;   ///< each matching frame (seeded)
  std::int64_t delay_us = 0;  ///< kDelay [us]
  std::vector<int> bytes;     ///< kCorrupt: the byte offsets
  std::vector<int> xor_mask;  ///< kCorrupt: xor each with (same length as bytes)
  int dlc = 0;                ///< kTruncate: the new length [bytes]
  /// kDrift: a little-endian signed 32-bit field at byte `drift_byte` (0x6064 in TPDO1: 2) gets
  /// drift_counts_per_sync [counts] more at each SYNC of the window, for drift_ramp_syncs SYNCs
  /// (0: the whole window), and keeps the offset it reached for the rest of the window
  int drift_byte = 0;
  std::int64_t drift_counts_per_sync = 0;
  std::int64_t drift_ramp_syncs = 0;
  bool rtr = false, extended = false, fd = false;  ///< kFlags
  std::uint32_t inject_id = 0;                     ///< kInject: the frame
  bool inject_error = false;  ///< kInject: an error frame (inject_id: its CAN_ERR class bits)
  std::vector<int> inject_data;
  std::int64_t max_hold_us = 20'000;  ///< kReorder: a held frame goes out at the latest then
  double rate_hz = 0;                 ///< kInject: how often [Hz]
  /// kInject on a modelled bus (FaultRules::bus_bitrate_bps): a frame pending at every
  /// arbitration while the window is open (a babbling idiot), instead of rate_hz
  bool full_rate = false;
  int line = 0;  ///< line in the rules file
};

struct FaultRules {
  std::filesystem::path file;
  std::uint64_t seed = 1;
  /// > 0: the bridge is the one bus both sides share, at this bitrate [bit/s]: every frame it
  /// forwards or injects waits for the bus and wins or loses its arbitration by identifier, and
  /// leaves when its worst-case bit time has passed. 0: frames are forwarded as they come.
  std::uint32_t bus_bitrate_bps = 0;
  std::uint32_t bus_data_bitrate_bps = 0;  ///< CAN FD data phase [bit/s]; 0: the nominal
  std::vector<FaultRule> rules;
};

/// Loads a fault rules file (TOML, `seed` and [[rule]] tables). Throws ConfigError.
FaultRules loadFaultRules(const std::filesystem::path& file);
const char* toString(FaultRule::Action action);

const char* toString(BusKind kind);
const char* toString(OuterLoop loop);
const char* toString(PlantMode mode);

}  // namespace stewart::config
