// The master's SYNC and PDO services (CiA 301) and EMCY intake: the SYNC producer with its
// counter, each cycle's TPDO1 collection and its judgement (late answers, duplicates,
// conflicts), the RPDOs, and each drive's emergency messages.
#include <cmath>
#include <cstdarg>
#include <cstdio>

#include "stewart/can/codec.hpp"
#include "stewart/master/master.hpp"

namespace stewart::master {

bool Master::onTpdo1(const can::Frame& f, std::int64_t now_ns) {
  const auto t = can::decodeTpdo1(f);
  if (!t) return false;
  DriveView& d = drives_[t->node - 1u];
  const bool late_answer =
      d.judge_first && !d.tpdo_in &&
      std::abs(t->position - d.late_position) < std::abs(t->position - d.fresh_position);
  d.judge_first = false;
  if (late_answer) {
    // The answer to the last SYNC, after this one: not this cycle's length.
    ++d.tpdo_frames;
    ++counters_.late_tpdos;
    ++counters_.tpdos;
    return true;
  }
  // The same data again within the cycle, or less than half a period after the last one
  // (a duplicate that crossed the next SYNC: in lockstep the SYNC follows the last TPDO at
  // once), is a duplicate (harmless). Other data in the cycle means two producers or a frame
  // from another cycle. The newest counts.
  const bool same = t->statusword == d.statusword && t->position == d.position;
  const bool soon = now_ns - d.tpdo_ns < static_cast<std::int64_t>(cfg_.period_us) * 500;
  if (same && (d.tpdo_in || soon)) {
    ++counters_.duplicate_tpdos;
  } else {
    ++d.tpdo_frames;
    if (d.tpdo_in) ++counters_.conflicting_tpdos;
  }
  d.tpdo_in = true;
  d.tpdo_ns = now_ns;
  d.statusword = t->statusword;
  d.position = t->position;
  if (phase_ == Phase::kStarted) d.operational_seen = true;
  ++counters_.tpdos;
  return true;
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

void Master::sendSync(std::int64_t now_ns) {
  (void)now_ns;
  counter_ = static_cast<std::uint8_t>(counter_ % can::kSyncCounterMax + 1);
  for (auto& d : drives_) {
    d.tpdo_in = false;
    d.judge_first = false;
  }
  send(*can::encode(can::Sync{counter_}));
  ++counters_.syncs;
}

void Master::expectAfterMiss(int node, double late_position, double fresh_position) {
  DriveView& d = drives_[static_cast<std::size_t>(node - 1)];
  d.judge_first = true;
  d.late_position = late_position;
  d.fresh_position = fresh_position;
}

bool Master::allTpdosIn() const {
  for (const auto& d : drives_)
    if (!d.tpdo_in) return false;
  return true;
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
