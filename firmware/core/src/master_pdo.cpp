// The master's SYNC and PDO services (CiA 301) and EMCY intake: the SYNC producer with its
// counter, the TPDO1s decoded for their reader (controller::TpdoIntake), the RPDOs, and each
// drive's emergency messages.

#include "stewart/can/codec.hpp"
#include "stewart/master/master.hpp"

namespace stewart::master {

std::optional<can::Tpdo1> Master::onTpdo1(const can::Frame& f) {
  const auto t = can::decodeTpdo1(f);
  if (!t) return std::nullopt;
  // Only an operational drive sends PDOs.
  if (phase_ == Phase::kStarted) drives_[t->node - 1u].operational_seen = true;
  ++counters_.tpdos;
  return *t;
}

bool Master::onEmcy(const can::Frame& f) {
  if (const auto e = can::decodeEmcy(f)) {
    DriveView& d = drives_[e->node - 1u];
    d.last_emcy = e->error_code;
    ++d.emcys;
    ++counters_.emcys;
    return true;
  }
  return false;
}

void Master::sendSync() {
  counter_ = static_cast<std::uint8_t>(counter_ % can::kSyncCounterMax + 1);
  send(*can::encode(can::Sync{counter_}));
  ++counters_.syncs;
}

void Master::sendRpdos(const std::array<std::uint16_t, kDrives>& controlword,
                       const std::array<std::int16_t, kDrives>& force_per_mille) {
  for (std::size_t i = 0; i < kDrives; ++i) {
    send(*can::encode(
        can::Rpdo1{static_cast<std::uint8_t>(i + 1), controlword[i], force_per_mille[i]}));
    ++counters_.rpdos;
  }
}

}  // namespace stewart::master
