// stewart-can2lcm: publishes every frame on a SocketCAN interface, with its kernel receive
// timestamp, on LCM (stewart_lcm::can_batch_t, batched), counting the kernel's drops and its own.
//
// A reader thread drains the socket (large SO_RCVBUF, SO_RXQ_OVFL read on every frame) into a
// lock-free ring; the main thread batches from the ring and publishes. A full ring drops the new
// frame and counts it (own_drops); each message carries both counters. Exit status: 0, 1 when the
// interface went down or a publish failed, 2 on bad arguments, an unreachable interface or LCM.
#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "stewart/can/socketcan.hpp"
#include "stewart/can2lcm/batcher.hpp"
#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"
#include "stewart/linux/spsc_ring.hpp"

namespace {

using namespace stewart;

std::atomic<int> g_signal{0};
void onSignal(int sig) {
  g_signal.store(sig);
}

struct Options {
  std::string iface, url, ready_file;
  can2lcm::BatchOptions batch;
  int rcvbuf_bytes = 8 << 20;
  double wall_limit_s = 0;  ///< --wall-limit [s], 0: until a signal
};

Options parse(int argc, char** argv) {
  Options o;
  double batch_age_ms = 2.0;
  CLI::App app{
      "Publishes every CAN frame seen on IFACE (classic, FD, error frames) with its kernel "
      "receive timestamp on LCM as stewart_lcm.can_batch_t, at most N frames per message "
      "and none older than MS in the bridge. Runs until SIGINT/SIGTERM or --wall-limit, "
      "then publishes what it holds and prints a JSON summary (frames, messages, "
      "kernel_drops, own_drops).",
      "stewart-can2lcm"};
  stewart::cli::conventions(app,
                            "stewart-can2lcm --can vcan0 --lcm 'udpm://239.255.76.67:7667?ttl=0'");
  stewart::cli::addCanFlag(app, o.iface)->required();
  app.add_option("--lcm", o.url, "LCM URL (udpm:// needs ttl=0)")
      ->required()
      ->check(stewart::cli::kLocalLcmUrl);
  app.add_option("--channel", o.batch.channel, "LCM channel")
      ->capture_default_str()
      ->check([](const std::string& c) {
        return c.empty() ? std::string("must not be empty") : std::string();
      });
  app.add_option("--batch", o.batch.max_frames, "frames per message at most")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--batch-age-ms", batch_age_ms, "no frame older than this in the bridge [ms]")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();
  app.add_option("--rcvbuf", o.rcvbuf_bytes, "SO_RCVBUF [bytes] (SO_RCVBUFFORCE as root)")
      ->check(CLI::Range(4096, 1 << 30))
      ->capture_default_str();
  stewart::cli::addWallLimitFlag(app, o.wall_limit_s);
  app.add_option("--ready-file", o.ready_file, "written once the socket is open");
  stewart::cli::parse(app, argc, argv);
  o.batch.max_age_ns = static_cast<std::int64_t>(batch_age_ms * 1e6);
  return o;
}

// 65536 frames: 0.33 s of the rig's 500 Hz traffic (~200,000 frames/s of vcan at most).
using Ring = linux_rt::SpscRing<can::Frame, 65536>;

struct ReaderState {
  std::atomic<bool> stop{false};
  std::atomic<std::int64_t> kernel_drops{0}, received{0};
  std::atomic<int> error{0};  // 1 network down, 2 socket error
  std::string error_text;     // written before `error` is set (release), read after (acquire)
};

void readLoop(can::SocketCanTransport& bus, Ring& ring, ReaderState& st) {
  can::Frame f;
  try {
    while (!st.stop.load(std::memory_order_relaxed)) {
      const auto r = bus.receive(f, std::chrono::milliseconds(20));
      if (r == can::ReceiveStatus::kTimeout) continue;
      if (r == can::ReceiveStatus::kNetworkDown) {
        st.error_text = "interface went down (ENETDOWN)";
        st.error.store(1, std::memory_order_release);
        return;
      }
      ring.push(f);  // a full ring counts the drop
      const auto s = bus.stats();
      st.kernel_drops.store(static_cast<std::int64_t>(s.kernel_drops), std::memory_order_relaxed);
      st.received.store(static_cast<std::int64_t>(s.received), std::memory_order_relaxed);
    }
  } catch (const can::TransportError& e) {
    st.error_text = e.what();
    st.error.store(2, std::memory_order_release);
  }
}

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  const Options o = parse(argc, argv);
  cli::onStopSignals(onSignal, cli::OnStop::kRestartCalls);

  std::unique_ptr<can::SocketCanTransport> bus;
  try {
    can::SocketCanOptions so;
    so.fd = true;  // receive classic and FD frames alike
    so.rcvbuf_bytes = o.rcvbuf_bytes;
    so.error_frames = true;
    bus = std::make_unique<can::SocketCanTransport>(o.iface, so);
  } catch (const can::TransportError& e) {
    std::fprintf(stderr, "stewart-can2lcm: error: cannot open CAN interface '%s': %s\n",
                 o.iface.c_str(), e.what());
    return 2;
  }
  if (bus->rcvbufBytes() < o.rcvbuf_bytes)
    std::fprintf(stderr,
                 "stewart-can2lcm: notice: SO_RCVBUF is %d bytes, not the %d asked for "
                 "(SO_RCVBUFFORCE needs CAP_NET_ADMIN; net.core.rmem_max caps SO_RCVBUF)\n",
                 bus->rcvbufBytes(), o.rcvbuf_bytes);
  lcm::LCM lc(o.url);
  if (!lc.good()) {
    std::fprintf(stderr,
                 "stewart-can2lcm: error: cannot open LCM at '%s' (is there a multicast route? "
                 "tools/vm/hil-env.sh adds one on lo)\n",
                 o.url.c_str());
    return 2;
  }
  std::unique_ptr<can2lcm::Batcher> batcher;
  try {
    batcher = std::make_unique<can2lcm::Batcher>(lc, o.batch);
  } catch (const std::invalid_argument& e) {
    stewart::cli::fail("stewart-can2lcm", e.what());
  }
  auto ring = std::make_unique<Ring>();
  ReaderState st;
  std::thread reader([&] { readLoop(*bus, *ring, st); });
  if (!o.ready_file.empty()) {
    if (std::FILE* f = std::fopen(o.ready_file.c_str(), "w")) {
      std::fprintf(f, "%s\n", o.iface.c_str());
      std::fclose(f);
    } else {
      std::fprintf(stderr, "stewart-can2lcm: error: cannot write --ready-file %s\n",
                   o.ready_file.c_str());
      st.stop = true;
      reader.join();
      return 2;
    }
  }
  std::fprintf(stderr, "stewart-can2lcm: %s -> %s on %s (batches of up to %d frames, %.1f ms)\n",
               o.iface.c_str(), o.url.c_str(), o.batch.channel.c_str(), o.batch.max_frames,
               static_cast<double>(o.batch.max_age_ns) / 1e6);

  const std::int64_t t0 = cli::monotonicNs();
  const std::int64_t end_ns =
      o.wall_limit_s > 0 ? t0 + static_cast<std::int64_t>(o.wall_limit_s * 1e9) : INT64_MAX;
  can::Frame f;
  std::int64_t frames_in = 0;
  auto drain = [&] {
    bool any = false;
    while (ring->pop(f)) {
      any = true;
      ++frames_in;
      batcher->setDrops(st.kernel_drops.load(std::memory_order_relaxed),
                        static_cast<std::int64_t>(ring->dropped()));
      batcher->add(f, cli::monotonicNs());
    }
    return any;
  };
  while (g_signal.load() == 0 && st.error.load(std::memory_order_acquire) == 0 &&
         cli::monotonicNs() < end_ns) {
    if (!drain()) std::this_thread::sleep_for(std::chrono::microseconds(200));
    batcher->flush(cli::monotonicNs());
  }
  // Stop reading, then publish everything that was received.
  st.stop = true;
  reader.join();
  drain();
  batcher->setDrops(st.kernel_drops.load(), static_cast<std::int64_t>(ring->dropped()));
  batcher->flush(cli::monotonicNs(), true);
  const double wall_s = static_cast<double>(cli::monotonicNs() - t0) / 1e9;
  const int err = st.error.load(std::memory_order_acquire);
  if (err != 0)
    std::fprintf(stderr, "stewart-can2lcm: error: %s: %s\n", o.iface.c_str(),
                 st.error_text.c_str());
  const nlohmann::ordered_json j = {
      {"interface", o.iface},
      {"channel", o.batch.channel},
      {"frames", batcher->framesPublished()},
      {"received", st.received.load()},
      {"messages", batcher->messagesPublished()},
      {"kernel_drops", st.kernel_drops.load()},
      {"own_drops", ring->dropped()},
      {"publish_failures", batcher->publishFailures()},
      {"rcvbuf_bytes", bus->rcvbufBytes()},
      {"wall_s", wall_s},
      {"frames_per_s", wall_s > 0 ? static_cast<double>(frames_in) / wall_s : 0.0},
  };
  std::cout << j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
            << std::endl;
  if (err != 0 || batcher->publishFailures() > 0) return 1;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<stewart::can::TransportError>("stewart-can2lcm",
                                                             [&] { return mainBody(argc, argv); });
}
