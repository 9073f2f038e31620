// Worst-case frame lengths and bus load (can_protocol/spec.md).
#include "stewart/can/busload.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "stewart/can/frame.hpp"

namespace stewart::can {

int classicFrameBits(int len) {
  if (len < 0 || len > 8) throw std::invalid_argument("classic CAN payload must be 0..8 bytes");
  return 55 + 10 * len;
}

int fdPayloadLength(int len) {
  static constexpr int kLengths[] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
  for (int l : kLengths)
    if (len <= l) return l;
  throw std::invalid_argument("CAN FD payload must be 0..64 bytes");
}

FdBits fdFrameBits(int len) {
  const int n = fdPayloadLength(len);
  const int crc = n <= 16 ? 17 : 21;
  // Arbitration SOF..BRS (17) and its worst-case stuff bits (4), then CRC delimiter, ACK slot,
  // ACK delimiter, EOF and IFS (13), all at the nominal rate.
  const int nominal = 17 + 4 + 13;
  // ESI + DLC (5), data, dynamic stuffing of those, stuff count (4), CRC, fixed stuff bits.
  const int data = 5 + 8 * n + (4 + 8 * n) / 4 + 4 + crc + (4 + crc + 3) / 4;
  return {nominal, data};
}

std::int64_t frameTimeNs(const Frame& f, double nominal_bps, double data_bps) {
  const double s =
      f.fd ? fdFrameSeconds(f.len, nominal_bps, f.brs && data_bps > 0.0 ? data_bps : nominal_bps)
           : classicFrameBits(f.len) / nominal_bps;
  return static_cast<std::int64_t>(std::llround(s * 1e9));
}

double fdFrameSeconds(int len, double nominal_bps, double data_bps) {
  const FdBits b = fdFrameBits(len);
  return b.nominal / nominal_bps + b.data / data_bps;
}

double BusLoad::maxRateHz(double ceiling) const {
  // load(f) = f * cycle_s + heartbeat_load  ->  f_max = (ceiling - heartbeat_load) / cycle_s
  return std::max(0.0, (ceiling - heartbeat_load) / cycle_s);
}

BusLoad busLoad(const BusLoadInput& in) {
  if (in.drives < 1 || in.drives > 126) throw std::invalid_argument("drives must be 1..126");
  if (!(in.rate_hz > 0) || !(in.nominal_bps > 0)) {
    throw std::invalid_argument("rate and bitrate must be > 0");
  }
  if (in.fd && !(in.data_bps >= in.nominal_bps)) {
    throw std::invalid_argument("CAN FD needs a data bitrate >= the nominal bitrate");
  }
  if (in.tpdo2_every < 1) throw std::invalid_argument("tpdo2_every must be >= 1");
  auto classic = [&](int len) { return classicFrameBits(len) / in.nominal_bps; };
  auto pdo = [&](int len) {
    return in.fd ? fdFrameSeconds(len, in.nominal_bps, in.data_bps) : classic(len);
  };
  BusLoad b;
  b.sync_s = classic(1);  // SYNC, heartbeats and SDO stay classic frames
  b.heartbeat_s = classic(1);
  b.rpdo1_s = pdo(4);
  b.tpdo1_s = pdo(6);
  b.tpdo2_s = pdo(6);
  b.cycle_s = b.sync_s + in.drives * (b.rpdo1_s + b.tpdo1_s);
  if (in.tpdo2) b.cycle_s += in.drives * b.tpdo2_s / in.tpdo2_every;
  b.cycle_bits = b.cycle_s * in.nominal_bps;
  b.heartbeat_load =
      in.heartbeat_period_s > 0 ? (in.drives + 1) * b.heartbeat_s / in.heartbeat_period_s : 0.0;
  b.load = in.rate_hz * b.cycle_s + b.heartbeat_load;
  return b;
}

std::string describe(const BusLoadInput& in, const BusLoad& b) {
  char buf[512];
  std::snprintf(
      buf, sizeof buf,
      "%d drives at %.1f Hz on %s %.0f bit/s%s%s: cycle %.1f us (%.0f bit times), "
      "load %.1f %% (heartbeats %.2f %%)",
      in.drives, in.rate_hz, in.fd ? "CAN FD" : "classic CAN", in.nominal_bps,
      in.fd ? (" / data " + std::to_string(static_cast<long>(in.data_bps)) + " bit/s").c_str() : "",
      in.tpdo2 ? (", TPDO2 every " + std::to_string(in.tpdo2_every) + " SYNC").c_str() : "",
      b.cycle_s * 1e6, b.cycle_bits, 100.0 * b.load, 100.0 * b.heartbeat_load);
  return buf;
}

}  // namespace stewart::can
