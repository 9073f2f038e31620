// One emulated CANopen CiA 402 drive (a leg's linear actuator): NMT state machine with boot-up
// and heartbeat producer, heartbeat consumer of the master (0x1016) with the 0x6007 reaction,
// an expedited SDO server over its object dictionary, PDOs built from the mapping records,
// synchronous semantics (sample at SYNC, RPDO applied at the next SYNC), SYNC and RPDO timeouts,
// software stroke limits and EMCY on every fault. Written against can::Transport; time is passed
// in (CLOCK_MONOTONIC ns), never read; no allocation after construction.
#pragma once

#include <cstdint>

#include "stewart/can/messages.hpp"
#include "stewart/can/transport.hpp"
#include "stewart/drive/object_dictionary.hpp"
#include "stewart/drive/power_state_machine.hpp"

namespace stewart::drive {

/// EMCY error codes the drive sends (can_protocol/spec.md, "EMCY").
namespace emcy {
inline constexpr std::uint16_t kReset = 0x0000;              ///< error reset / no error
inline constexpr std::uint16_t kCommunication = 0x8100;      ///< SYNC loss, NMT left operational
inline constexpr std::uint16_t kHeartbeat = 0x8130;          ///< heartbeat consumer timeout
inline constexpr std::uint16_t kPdoLength = 0x8210;          ///< RPDO too short: not processed
inline constexpr std::uint16_t kPdoLengthExceeded = 0x8220;  ///< RPDO too long: prefix used
inline constexpr std::uint16_t kSyncLength = 0x8240;         ///< SYNC with an unexpected length
inline constexpr std::uint16_t kRpdoTimeout = 0x8250;        ///< no RPDO for too many SYNCs
inline constexpr std::uint16_t kPositionLimit = 0x8612;      ///< outside 0x607D while enabled
inline constexpr std::uint16_t kDeviceHardware = 0x5000;     ///< a raised drive fault (default)
/// Device specific (CiA 301's 0xFFxx): the emulation's physics cannot keep real time, so what
/// the drive measures lags the bus (stewart-plant only; a real drive never sends it).
inline constexpr std::uint16_t kPhysicsOverrun = 0xFF01;
}  // namespace emcy

/// Vendor byte 0 of the EMCY frames with code kCommunication.
namespace emcy_reason {
inline constexpr std::uint8_t kSyncTimeout = 1;
inline constexpr std::uint8_t kNmtLeftOperational = 2;
}  // namespace emcy_reason

struct DriveSettings {
  int sync_timeout_periods = 3;  ///< SYNC loss after this many 0x1006 periods (0: off)
  int rpdo_timeout_periods = 3;  ///< RPDO loss after this many SYNCs while enabled (0: off)
  /// After the quick stop ramp (0x6085) has reached standstill the drive keeps its loop holding
  /// the leg while the holding brake closes, and only then disables the power stage. Without a
  /// brake: the ramp time, one 0x1006 period and this delay (its data-sheet closing time).
  std::int64_t brake_close_delay_ns = 20'000'000;
  /// With a brake the stop ends when the brake reports closed (brakeClosed()), at the latest
  /// this long after the time above (a leg that never comes to standstill: the power stage goes
  /// off and the brake closes on a moving leg).
  bool brake = false;
  std::int64_t standstill_timeout_ns = 500'000'000;
  bool quick_stop_on_sync = false;  ///< count the quick stop in SYNC periods (lockstep), not ns
  bool fd = false;                  ///< send TPDO2 as a CAN FD frame with BRS
  /// 0x608F:1, encoder increments per revolution of the 1 mm screw (object_dictionary.cpp).
  std::uint32_t encoder_increments_per_rev = 10000;
};

/// What the plant measures at SYNC for this drive (already quantized).
struct Sample {
  std::int32_t position = 0;      ///< 0x6064 [increments]
  std::int32_t velocity = 0;      ///< 0x606C [increments/s]
  std::int16_t force_actual = 0;  ///< 0x6077 [per-mille of 0x6076]
};

/// What the drive asks the actuator to do until the next SYNC.
struct ForceCommand {
  enum class Mode : std::uint8_t {
    kOff,     ///< no force (not enabled, fault): the leg is free
    kTarget,  ///< follow the target force
    kStop,    ///< quick stop or fault reaction: the drive's own loop brings the leg to
              ///< standstill on the 0x6085 ramp and holds it there, limited to max_force_N
  };
  Mode mode = Mode::kOff;
  std::uint32_t decel_inc_per_s2 = 0;  ///< kStop: 0x6085, the ramp [increments/s^2]
  double target_N = 0;                 ///< 0x6071 x 0x6076 / 10^6, clamped to +-max_force_N [N]
  double max_force_N = 0;              ///< 0x6072 x 0x6076 / 10^6 [N]
};

struct DriveCounters {
  std::uint64_t syncs = 0, tpdos_sent = 0, rpdos_received = 0, sdo_requests = 0;
  std::uint64_t sdo_aborts = 0, emcys_sent = 0, heartbeats_sent = 0;
  std::uint64_t sync_timeouts = 0, rpdo_timeouts = 0, heartbeat_timeouts = 0;
  std::uint64_t send_failures = 0;
};

class Drive {
 public:
  Drive(std::uint8_t node, const DriveSettings& settings, can::Transport& tx);

  /// Power-on: initialisation, boot-up message, pre-operational.
  void powerOn(std::int64_t now_ns);
  /// A frame from the bus other than SYNC (NMT, RPDO, SDO, heartbeats); others are ignored.
  void onFrame(const can::Frame& frame, std::int64_t now_ns);
  /// SYNC: applies the RPDO received since the last SYNC, samples `s` and sends the TPDOs due.
  void onSync(std::uint8_t counter, std::int64_t now_ns, const Sample& s);
  /// A SYNC whose length does not match 0x1019 (a counter 1..240 expected): EMCY 0x8240 in
  /// operational, the SYNC is not acted on.
  void onBadSync();
  /// Timers: heartbeat producer, heartbeat consumer, SYNC timeout, end of a quick stop.
  void poll(std::int64_t now_ns);
  /// The earliest time poll() has something to do [ns].
  std::int64_t nextDeadline() const;
  /// What the drive sends on a schedule (its heartbeat, event TPDOs), without its watchdogs:
  /// for a plant whose physics has not yet reached `now_ns`, whose watchdogs then act later at
  /// their own time (pollWatchdogs).
  void pollSends(std::int64_t now_ns);
  /// The timers that change what the drive does (heartbeat consumer, SYNC timeout, end of a
  /// quick stop, a reaction's completion), not what it sends on a schedule (its heartbeat and
  /// event TPDOs): for a plant that catches up on time it was not given, at each timer's time.
  void pollWatchdogs(std::int64_t now_ns);
  /// The earliest time pollWatchdogs() has something to do [ns].
  std::int64_t nextWatchdogDeadline() const;

  /// The emulation cannot keep real time (Plant): EMCY kPhysicsOverrun with the manufacturer
  /// bit of 0x1001, in pre-operational and operational; no state change.
  void reportOverrun();
  /// A drive fault (the scenario's "drive_fault", or the drive's own): EMCY, fault reaction.
  void raiseFault(std::uint16_t code, std::int64_t now_ns);
  /// The holding brake's feedback: closed (holding) or open. A stop on the ramp ends when it has
  /// closed.
  void setBrakeClosed(bool closed) { brake_closed_ = closed; }
  /// Safe torque off (the scenario's "sto"): while on, the power stage is off and stays off:
  /// the drive is in switch on disabled (statusword without voltage enabled), applies no force
  /// and refuses the enable sequence; no EMCY (STO is an input, not a drive fault). Off again:
  /// the master may enable it as after power-up.
  void setSafeTorqueOff(bool on);
  /// Fault hooks of the scenario: stop producing heartbeats; stop sending TPDOs.
  void setHeartbeatMuted(bool muted) { heartbeat_muted_ = muted; }
  void setTpdoDropped(bool dropped) { tpdo_dropped_ = dropped; }

  std::uint8_t node() const { return node_; }
  can::NmtState nmtState() const { return nmt_; }
  State powerState() const { return psm_.state(); }
  ForceCommand force() const;
  const ObjectDictionary& od() const { return od_; }
  const DriveCounters& counters() const { return counters_; }
  /// Communication cycle period 0x1006 [ns].
  std::int64_t cyclePeriodNs() const;

 private:
  void bootUp(std::int64_t now_ns);
  void onNmt(const can::Nmt& m, std::int64_t now_ns);
  void onSdo(const can::Frame& f, std::int64_t now_ns);
  void onRpdo(int k, const can::Frame& f, std::int64_t now_ns);
  void onHeartbeat(const can::Heartbeat& hb, std::int64_t now_ns);
  /// 0 if the SDO download may be done, else the abort code.
  std::uint32_t checkDownload(const OdEntry& e, std::uint32_t value) const;
  void afterDownload(const OdEntry& e, std::int64_t now_ns);
  void applyControlword(std::uint16_t cw, std::int64_t now_ns);
  void connectionAbort(std::uint16_t code, std::uint8_t reason, std::int64_t now_ns);
  /// Starts the timer of a stop on the quick stop ramp (quick stop active, or a fault reaction
  /// with 0x605E = 2): ramp time from 0x606C and 0x6085, one period, the brake closing time.
  void startStop(std::int64_t now_ns);
  /// Ends a quick stop or fault reaction whose time is up (transition 12 or 14).
  void endStopIfDue(std::int64_t now_ns, bool on_sync);
  void sendEmcy(std::uint16_t code, std::uint8_t reason);
  /// The producer heartbeat 0x1017, if due.
  void heartbeatIfDue(std::int64_t now_ns);
  /// TPDO k's payload from its mapping, into `f` (id and data).
  void buildTpdo(int k, can::Frame& f) const;
  void sendTpdo(int k, const can::Frame& f, std::int64_t now_ns);
  /// Event-driven TPDOs (transmission type 254/255): sent when their data changed since they
  /// were last sent, or their event timer (sub 5) ran out, never within the inhibit time.
  void eventTpdos(std::int64_t now_ns);
  void send(const can::Frame& f);
  void updateStatusword();
  /// A mapping entry (index << 16 | sub << 8 | bits) that may go into a PDO (an RPDO: writable).
  bool entryMappable(std::uint32_t entry, bool receive) const;
  /// 0 if the first `count` entries of map record `map` form a valid PDO, else the abort code.
  std::uint32_t checkMapping(std::uint16_t map, bool receive, std::uint32_t count) const;
  /// 0 if a PDO record (communication or mapping) may take `value`, else the abort code.
  std::uint32_t checkPdoDownload(const OdEntry& e, std::uint32_t value) const;
  /// Sets 0x603F and 0x1001 (generic + `register_bits`) and sends the EMCY.
  void reportError(std::uint16_t code, std::uint8_t reason, std::uint8_t register_bits);

  std::uint8_t node_;
  DriveSettings settings_;
  can::Transport& tx_;
  ObjectDictionary od_;
  PowerStateMachine psm_;
  can::NmtState nmt_ = can::NmtState::kBootUp;
  bool powered_ = false;

  std::int64_t next_heartbeat_ns_ = 0;
  bool master_seen_ = false;  ///< heartbeat consumer armed by the first master heartbeat
  std::int64_t master_last_ns_ = 0;
  bool sync_seen_ = false;  ///< SYNC timeout armed by the first SYNC in operational
  bool sync_lost_ = false;
  std::int64_t last_sync_ns_ = 0;
  bool stopping_ = false;      ///< a stop on the quick stop ramp is timed
  bool brake_closed_ = false;  ///< the brake's feedback
  std::int64_t quick_stop_end_ns_ = 0;
  std::int64_t stop_ns_ = 0;             ///< its duration [ns]
  std::int64_t quick_stop_sync_ns_ = 0;  ///< SYNC periods elapsed in the stop [ns]
  bool reaction_pending_ = false;        ///< fault reaction active: done at the next poll

  // What synchronous RPDOs brought in this cycle, applied at the next SYNC (each object only
  // if a PDO mapped it).
  bool rpdo_pending_ = false;
  bool pending_has_controlword_ = false, pending_has_target_ = false;
  std::uint16_t pending_controlword_ = 0;
  std::uint32_t pending_target_ = 0;
  bool rpdo_since_sync_ = false;  ///< any RPDO (synchronous or not) since the last SYNC
  int syncs_without_rpdo_ = 0;
  struct TpdoState {
    int sync_count = 0;        ///< SYNCs since the last transmission (types 1..240)
    bool sent = false;         ///< sent since NMT operational was entered
    std::int64_t last_ns = 0;  ///< when it was last sent
    can::Frame last{};         ///< what it last sent (types 0, 254, 255 compare with it)
  };
  TpdoState tpdo_[kPdos];

  bool heartbeat_muted_ = false, tpdo_dropped_ = false, sto_ = false;
  DriveCounters counters_;
};

}  // namespace stewart::drive
