// Worst-case bus-load calculator (can_protocol/spec.md, "Bus budget"): bits per frame for
// classic CAN and CAN FD, load per cycle for N drives at a rate, and the highest rate under a
// ceiling. Used by the controller at start-up and by `stewart-hil busload` (via stewart-busload).
#pragma once

#include <cstdint>
#include <string>

namespace stewart::can {

/// Worst-case bits of a classic data frame, 11-bit id, `len` 0..8 bytes: 55 + 10 len.
int classicFrameBits(int len);

/// CAN FD payload length rounded up to a valid FD length (0..8, 12, 16, 20, 24, 32, 48, 64).
int fdPayloadLength(int len);

/// Worst-case duration [s] of a CAN FD frame with bit-rate switch: arbitration and frame end at
/// `nominal_bps`, data phase at `data_bps` (spec.md gives the bit counts).
double fdFrameSeconds(int len, double nominal_bps, double data_bps);
struct Frame;
/// Worst-case transmission time of `f` [ns]: classic (55 + 10 n) bits at `nominal_bps`; FD
/// with bit-rate switch: arbitration at the nominal rate, data phase at `data_bps` (0 or
/// without BRS: the nominal rate).
std::int64_t frameTimeNs(const Frame& f, double nominal_bps, double data_bps);

/// Worst-case bits of a CAN FD frame: {at the nominal rate, at the data rate}.
struct FdBits {
  int nominal;
  int data;
};
FdBits fdFrameBits(int len);

struct BusLoadInput {
  int drives = 6;
  double rate_hz = 500.0;
  bool fd = false;
  double nominal_bps = 1e6;
  double data_bps = 0.0;  ///< FD only
  bool tpdo2 = false;     ///< TPDO2 on every `tpdo2_every` SYNC
  int tpdo2_every = 1;
  double heartbeat_period_s = 0.1;  ///< drives and master; 0 = not counted
};

struct BusLoad {
  double sync_s = 0, rpdo1_s = 0, tpdo1_s = 0, tpdo2_s = 0, heartbeat_s = 0;  ///< per frame [s]
  double cycle_s = 0;         ///< bus time of one cycle's PDOs and SYNC [s]
  double cycle_bits = 0;      ///< the same in nominal-rate bit times
  double load = 0;            ///< fraction of the bus, heartbeats included
  double heartbeat_load = 0;  ///< fraction taken by heartbeats alone
  /// Highest rate [Hz] whose load stays at or below `ceiling`.
  double maxRateHz(double ceiling) const;
};

BusLoad busLoad(const BusLoadInput& in);

/// One line with the numbers, e.g. for the controller's refusal message.
std::string describe(const BusLoadInput& in, const BusLoad& load);

}  // namespace stewart::can
