// stewart-can-pacer: sends numbered classic CAN frames on a SocketCAN interface in cycles of K
// frames at a fixed rate (CLOCK_MONOTONIC absolute deadlines), like the rig's bus traffic, so a
// receiver can check count, order, content and kernel-timestamp latency. Until the can_protocol
// transport lands this is a raw socket of its own.
//
// Frame n: id = id_base + (n % K), 8 data bytes: n (u32 LE), CLOCK_REALTIME send time in us
// modulo 2^32 (u32 LE). ENOBUFS policy: wait for POLLOUT (up to 1 s) and resend the same frame;
// a frame is never dropped silently. Exit status: 0, 1 on a send error, 2 on bad arguments,
// 128 + signal when interrupted.
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>

#include "stewart/cli/cli.hpp"
#include "stewart/cli/process.hpp"

namespace {

volatile std::sig_atomic_t g_signal = 0;
void onSignal(int sig) {
  g_signal = sig;
}

std::uint32_t realtimeMicros() {
  const auto us = static_cast<std::uint64_t>(stewart::cli::clockNs(CLOCK_REALTIME)) / 1000u;
  return static_cast<std::uint32_t>(us & 0xffffffffu);
}

void put32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  std::string iface;
  long frames = 10000, rate_hz = 500, per_cycle = 13, id_base = 0x100;
  CLI::App app{
      "Sends N numbered frames in cycles of K frames at HZ cycles/s, ids ID..ID+K-1; "
      "a JSON summary on stdout.",
      "stewart-can-pacer"};
  stewart::cli::conventions(
      app, "stewart-can-pacer --can vcan0 --frames 10000 --rate 500 --per-cycle 13");
  stewart::cli::addCanFlag(app, iface)->required();
  app.add_option("--frames", frames, "frames to send")
      ->check(CLI::Range(1L, 100'000'000L))
      ->capture_default_str();
  app.add_option("--rate", rate_hz, "cycles per second [Hz]")
      ->check(CLI::Range(1L, 10'000L))
      ->capture_default_str();
  app.add_option("--per-cycle", per_cycle, "frames per cycle")
      ->check(CLI::Range(1L, 1000L))
      ->capture_default_str();
  app.add_option("--id-base", id_base, "first CAN-ID")
      ->check(CLI::Range(0L, 0x7ffL))
      ->capture_default_str();
  stewart::cli::parse(app, argc, argv);
  if (iface.size() >= IFNAMSIZ)
    stewart::cli::fail("stewart-can-pacer", "interface name too long: " + iface);
  if (id_base + per_cycle - 1 > 0x7ff)
    stewart::cli::fail("stewart-can-pacer", "--id-base + --per-cycle exceeds the 11-bit id range");

  const int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) {
    std::fprintf(stderr, "stewart-can-pacer: error: socket(PF_CAN) for %s: %s (errno %d)%s\n",
                 iface.c_str(), std::strerror(errno), errno,
                 errno == EAFNOSUPPORT ? ": this kernel has no CAN support" : "");
    return 1;
  }
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface.c_str(), IFNAMSIZ - 1);
  if (ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
    std::fprintf(stderr, "stewart-can-pacer: error: interface %s: %s (errno %d)\n", iface.c_str(),
                 std::strerror(errno), errno);
    return 1;
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    std::fprintf(stderr, "stewart-can-pacer: error: bind %s: %s (errno %d)\n", iface.c_str(),
                 std::strerror(errno), errno);
    return 1;
  }

  // Send only: an empty filter list receives nothing, so no receive queue fills up.
  setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, nullptr, 0);
  stewart::cli::onStopSignals(onSignal, stewart::cli::OnStop::kRestartCalls);
  const long period_ns = 1'000'000'000L / rate_hz;
  timespec deadline{};
  clock_gettime(CLOCK_MONOTONIC, &deadline);
  long sent = 0, cycles = 0, skipped_slots = 0, enobufs = 0;
  while (sent < frames && g_signal == 0) {
    deadline.tv_nsec += period_ns;
    while (deadline.tv_nsec >= 1'000'000'000L) {
      deadline.tv_nsec -= 1'000'000'000L;
      ++deadline.tv_sec;
    }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) == EINTR) {
      if (g_signal != 0) break;
    }
    timespec now{};
    clock_gettime(CLOCK_MONOTONIC, &now);
    // A cycle that starts more than one period late is counted, never caught up by bursts.
    const long late_ns =
        (now.tv_sec - deadline.tv_sec) * 1'000'000'000L + (now.tv_nsec - deadline.tv_nsec);
    if (late_ns > period_ns) {
      // Skip the slots already missed, on the same grid (no drift): no catch-up burst.
      const long missed = late_ns / period_ns;
      skipped_slots += missed;
      const long skip_ns = missed * period_ns;
      deadline.tv_sec += skip_ns / 1'000'000'000L;
      deadline.tv_nsec += skip_ns % 1'000'000'000L;
      if (deadline.tv_nsec >= 1'000'000'000L) {
        deadline.tv_nsec -= 1'000'000'000L;
        ++deadline.tv_sec;
      }
    }
    for (long k = 0; k < per_cycle && sent < frames && g_signal == 0; ++k) {
      can_frame f{};
      f.can_id = static_cast<canid_t>(id_base + (sent % per_cycle));
      f.len = 8;
      put32(f.data, static_cast<std::uint32_t>(sent));
      put32(f.data + 4, realtimeMicros());
      for (;;) {
        const ssize_t n = write(fd, &f, sizeof f);
        if (n == static_cast<ssize_t>(sizeof f)) break;
        if (n < 0 && errno == ENOBUFS) {
          ++enobufs;
          pollfd p{fd, POLLOUT, 0};
          if (poll(&p, 1, 1000) <= 0) {
            std::fprintf(stderr, "stewart-can-pacer: error: %s stayed full for 1 s (ENOBUFS)\n",
                         iface.c_str());
            return 1;
          }
          continue;
        }
        if (n < 0 && errno == EINTR) continue;
        std::fprintf(
            stderr, "stewart-can-pacer: error: write to %s after %ld frames: %s (errno %d)\n",
            iface.c_str(), sent, n < 0 ? std::strerror(errno) : "short write", n < 0 ? errno : 0);
        return 1;
      }
      ++sent;
    }
    ++cycles;
  }
  close(fd);
  std::printf(
      "{\"frames_sent\": %ld, \"cycles\": %ld, \"skipped_slots\": %ld, \"enobufs_retries\": %ld, "
      "\"rate_hz\": %ld, \"per_cycle\": %ld}\n",
      sent, cycles, skipped_slots, enobufs, rate_hz, per_cycle);
  if (g_signal != 0) return 128 + g_signal;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<>("stewart-can-pacer", [&] { return mainBody(argc, argv); });
}
