// The controller's telemetry thread: it drains a preallocated ring of the tick's cycle records
// into LCM (CONTROLLER_STATUS) and the CSV, and prints state changes and progress; the tick never
// waits for it and never allocates for it.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>
#include <thread>

#include "stewart/controller/controller.hpp"
#include "stewart/linux/spsc_ring.hpp"

namespace stewart::linux_rt {

/// What crosses the ring: the cycle and the running statistics at that cycle.
struct Telemetry {
  controller::CycleRecord r;
  double period_mean_s = 0, period_std_s = 0, exec_mean_s = 0, exec_std_s = 0;
  char notice[160] = "";  ///< printed by the telemetry thread (e.g. a refused fault reset)
};
using Ring = linux_rt::SpscRing<Telemetry, 8192>;

/// The telemetry thread: drains the ring into LCM and the CSV; the tick never waits for it.
class TelemetryWriter {
 public:
  /// progress_s > 0: a progress line every progress_s of wall time, of duration_s (0: open).
  TelemetryWriter(Ring& ring, lcm::LCM* lc, std::FILE* csv, double progress_s, double duration_s)
      : ring_(ring), lc_(lc), csv_(csv), progress_s_(progress_s), duration_s_(duration_s) {
    thread_ = std::thread([this] { loop(); });
  }
  ~TelemetryWriter() { finish(); }
  void finish() {
    if (!thread_.joinable()) return;
    done_.store(true, std::memory_order_release);
    thread_.join();
  }
  std::int64_t published() const { return published_; }

 private:
  void loop();
  void write(const Telemetry& t);
  /// "progress: cycle N, t X s of D s, STATE" when progress_s_ of wall time have passed.
  void progress(const controller::CycleRecord& r);

  Ring& ring_;
  lcm::LCM* lc_;
  std::FILE* csv_;
  double progress_s_, duration_s_;
  std::chrono::steady_clock::time_point last_progress_{};
  std::atomic<bool> done_{false};
  std::int64_t published_ = 0;
  controller::RunState last_state_ = controller::RunState::kBooting;
  std::thread thread_;
};

}  // namespace stewart::linux_rt
