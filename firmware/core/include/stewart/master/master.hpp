// The CANopen master (node 127) of the six drives, portable: boot (NMT reset communication, wait
// for the boot-ups), SDO configuration of every drive with read-back, NMT start, the SYNC
// producer with its counter, the master's heartbeat, the CiA 402 enable sequence, TPDO1
// decoding (controller::TpdoIntake judges them), a heartbeat consumer of every drive and EMCY
// bookkeeping. Frames go out through can::Transport; time is passed in (CLOCK_MONOTONIC ns),
// never read; nothing allocates after construction (the SDO plan is built in the constructor).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "stewart/can/busload.hpp"
#include "stewart/can/messages.hpp"
#include "stewart/can/transport.hpp"

namespace stewart::master {

inline constexpr int kDrives = 6;

/// One object the master writes to each drive in pre-operational and reads back.
struct SdoItem {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint32_t value = 0;
  std::uint8_t size = 0;  ///< bytes: 1, 2 or 4
  /// A drive may not have this object: its abort 0x06020000 (object does not exist) skips the
  /// item (e.g. RPDO2-4 / TPDO2-4, which the plan only makes invalid); any other abort fails.
  bool may_be_absent = false;
};

/// What became of one plan row on one drive.
struct SdoOutcome {
  enum class Status : std::uint8_t {
    kPending,   ///< not reached (yet, or the start-up stopped before it)
    kVerified,  ///< written and read back equal
    kAbsent,    ///< the drive has no such object (0x06020000) and the row may be absent
    kRefused,   ///< the write or the read-back was aborted (abort_code), or no answer
    kMismatch,  ///< read back other than written (read_back)
  };
  Status status = Status::kPending;
  std::uint32_t read_back = 0;   ///< kVerified, kMismatch: what the upload returned
  std::uint32_t abort_code = 0;  ///< kRefused, kAbsent: the SDO abort (0: no answer)
};
const char* toString(SdoOutcome::Status s);

struct MasterConfig {
  std::uint32_t period_us = 2000;                  ///< 0x1006 [us]
  std::uint16_t master_heartbeat_ms = 100;         ///< the master's own heartbeat period
  std::uint16_t drive_heartbeat_ms = 100;          ///< 0x1017 written to the drives
  std::uint16_t consumer_time_ms = 200;            ///< 0x1016:1 written to the drives
  std::uint16_t drive_heartbeat_timeout_ms = 250;  ///< master's consumer of each drive
  std::uint32_t rated_force_mN = 500000;           ///< 0x6076
  std::uint16_t max_force_per_mille = 3000;        ///< 0x6072
  std::array<std::int32_t, kDrives> limit_min{};   ///< 0x607D:1 [increments]
  std::array<std::int32_t, kDrives> limit_max{};   ///< 0x607D:2 [increments]
  std::int16_t abort_option = 3;                   ///< 0x6007: quick stop on master loss
  /// 0x6085 [increments/s^2]; 0x605A and 0x605E are written 2 (slow down on the quick stop ramp)
  std::uint32_t quick_stop_deceleration = 200'000'000;
  std::int64_t boot_timeout_ns = 3'000'000'000;  ///< all boot-ups within this
  std::int64_t sdo_timeout_ns = 500'000'000;     ///< each SDO answer within this
};

enum class Phase : std::uint8_t {
  kIdle,
  kWaitBootUp,  ///< NMT reset communication sent, waiting for six boot-ups
  kConfigure,   ///< SDO downloads and read-backs
  kStarted,     ///< NMT start sent: SYNC, PDOs and heartbeats run
  kFailed,      ///< boot failed: error() says why
};
const char* toString(Phase p);

/// What the master knows about one drive. Its TPDO1s (statusword, position) are process data:
/// the master decodes them and hands them on (onFrame), controller::TpdoIntake judges them.
struct DriveView {
  bool booted = false;
  can::NmtState nmt = can::NmtState::kBootUp;
  std::int64_t last_heartbeat_ns = 0;
  bool heartbeat_lost = false;  ///< no heartbeat for drive_heartbeat_timeout_ms (until the next)
  std::uint16_t last_emcy = 0;
  std::uint32_t emcys = 0;
  /// Seen operational since NMT start (an operational heartbeat or a TPDO1, which only an
  /// operational drive sends): from then on any other NMT state is a loss (nmt_lost).
  bool operational_seen = false;
  /// Latched: the started drive sent a boot-up, or a heartbeat other than operational once it
  /// had been operational. It lost its PDO configuration (a reset) or stopped its PDOs.
  bool nmt_lost = false;
};

struct MasterCounters {
  std::uint64_t syncs = 0, tpdos = 0, rpdos = 0, sdo_requests = 0;
  std::uint64_t emcys = 0, send_failures = 0, heartbeats = 0;
  std::uint64_t tx_refused = 0;   ///< of send_failures: refused by a full TX queue (ENOBUFS)
  std::uint64_t tx_net_down = 0;  ///< of send_failures: the interface was down (ENETDOWN)
  std::uint64_t sdo_absent = 0;   ///< plan items a drive does not have (0x06020000, allowed)
  // Anomalies on the bus (docs/reliability.md says which of them are faults; those of the
  // TPDO1s are controller::TpdoIntake's):
  std::uint64_t foreign_syncs = 0;  ///< a SYNC this master did not send (0x080 received)
  /// A frame with one of the rig's 11-bit identifiers that is not what the protocol sends
  /// there: a remote frame, a 29-bit or FD frame with that number, or a wrong length.
  std::uint64_t malformed_frames = 0;
  std::uint64_t unexpected_nmt = 0;  ///< boot-ups / non-operational heartbeats after start
};

class Master {
 public:
  Master(const MasterConfig& config, can::Transport& tx);

  /// Starts the boot: NMT reset communication to all, then waits for the boot-ups.
  void startBoot(std::int64_t now_ns);
  /// Every frame from the bus. A drive's TPDO1 is returned decoded, for the process data's
  /// reader (controller::TpdoIntake); the master only counts it.
  std::optional<can::Tpdo1> onFrame(const can::Frame& f, std::int64_t now_ns);
  /// Boot progress and timeouts, the master's heartbeat, the drives' heartbeat consumer.
  void poll(std::int64_t now_ns);

  /// The cycle: SYNC (counter 1..240).
  void sendSync();
  /// RPDO1 to every drive: controlword and target force [per-mille of 0x6076].
  void sendRpdos(const std::array<std::uint16_t, kDrives>& controlword,
                 const std::array<std::int16_t, kDrives>& force_per_mille);
  /// NMT to all (e.g. stop at shutdown).
  void sendNmt(can::NmtCommand c);

  Phase phase() const { return phase_; }
  /// Why the boot failed: names the node, the object and both values (a fixed buffer).
  const char* error() const { return error_; }
  const DriveView& drive(int node) const { return drives_[static_cast<std::size_t>(node - 1)]; }
  const MasterCounters& counters() const { return counters_; }
  std::uint8_t syncCounter() const { return counter_; }
  /// The SDO configuration the master writes to node `node` (for docs and tests).
  const SdoItem* plan(int node, int& count) const;
  /// What became of row `row` (0-based, in plan order) on node `node` (1..6).
  const SdoOutcome& outcome(int node, int row) const {
    return outcome_[static_cast<std::size_t>(node - 1)][static_cast<std::size_t>(row)];
  }

 private:
  void send(const can::Frame& f);
  // The services' handlers of received frames (false: the frame does not decode).
  std::optional<can::Tpdo1> onTpdo1(const can::Frame& f);      // master_pdo.cpp
  bool onEmcy(const can::Frame& f);                            // master_pdo.cpp
  bool onHeartbeat(const can::Frame& f, std::int64_t now_ns);  // master_nmt.cpp
  bool onSdoFrame(const can::Frame& f, std::int64_t now_ns);   // master_sdo.cpp
  void pollBoot(std::int64_t now_ns);                          // master_nmt.cpp
  void pollConfigure(std::int64_t now_ns);                     // master_sdo.cpp
  void pollStarted(std::int64_t now_ns);                       // master_nmt.cpp
  void sendSdo(int i, std::int64_t now_ns);
  void onSdo(int i, const can::Sdo& r, std::int64_t now_ns);
  /// Drive `i`'s next SDO of the plan, or NMT start once every drive is done.
  void next(int i, std::int64_t now_ns);
  void fail(const char* fmt, ...);

  static constexpr int kPlanMax = 40;
  MasterConfig cfg_;
  can::Transport& tx_;
  Phase phase_ = Phase::kIdle;
  std::int64_t boot_deadline_ns_ = 0, next_heartbeat_ns_ = 0;
  std::array<DriveView, kDrives> drives_{};
  std::array<std::array<SdoItem, kPlanMax>, kDrives> plan_{};
  std::array<std::array<SdoOutcome, kPlanMax>, kDrives> outcome_{};
  int plan_count_ = 0;
  std::array<int, kDrives> step_{};  ///< 2 k: write item k; 2 k + 1: read it back
  std::array<std::int64_t, kDrives> sdo_deadline_{};
  std::uint8_t counter_ = 0;
  MasterCounters counters_;
  char error_[256] = "";
};

/// The start-up check of the bus budget: the cycle's worst-case load against the ceiling.
struct BudgetCheck {
  bool ok = false;
  can::BusLoad load;
  std::string message;  ///< the numbers; on refusal also the ceiling and the highest rate
};
BudgetCheck checkBusBudget(const can::BusLoadInput& in, double ceiling);

/// The controlword that moves a drive one step along the enable sequence of spec.md (shutdown,
/// switch on, enable operation) from the state its statusword reports; fault: fault reset.
std::uint16_t enableStep(std::uint16_t statusword);

}  // namespace stewart::master
