// SocketCAN raw transport. Every syscall is checked; drops are counted from SO_RXQ_OVFL, which
// the kernel reports as a cumulative count on the next frame queued after a drop.
#include "stewart/can/socketcan.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace stewart::can {
namespace {

std::string stepMessage(const std::string& iface, const std::string& step, int err) {
  std::string m =
      "CAN interface " + iface + ": " + step + " failed (errno " + std::to_string(err) + ")";
  if (err == EAFNOSUPPORT) m += ": this kernel has no CAN support (CONFIG_CAN)";
  if (err == ENODEV) m += ": no such interface (create it: stewart-hil vcan up " + iface + ")";
  if (err == ENETDOWN) m += ": the interface is down";
  return m;
}

int pollFor(int fd, short events, std::chrono::nanoseconds timeout) {
  pollfd p{fd, events, 0};
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(timeout).count();
  const int timeout_ms = timeout.count() <= 0 ? 0 : static_cast<int>(std::max<long long>(1, ms));
  int r;
  do {
    r = ::poll(&p, 1, timeout_ms);
  } while (r < 0 && errno == EINTR);
  if (r > 0 && (p.revents & POLLERR) != 0 && (events & POLLIN) == 0) return -1;
  return r;
}

}  // namespace

TransportError::TransportError(const std::string& iface, const std::string& step, int err)
    : std::system_error(err, std::generic_category(), stepMessage(iface, step, err)),
      iface_(iface) {}

SocketCanTransport::SocketCanTransport(const std::string& iface, const SocketCanOptions& options)
    : iface_(iface), options_(options) {
  if (iface.empty() || iface.size() >= IFNAMSIZ)
    throw TransportError(iface, "interface name", EINVAL);
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) throw TransportError(iface, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", errno);
  auto fail = [&](const char* step) {
    const int err = errno;
    ::close(fd_);
    fd_ = -1;
    throw TransportError(iface, step, err);
  };
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, iface.c_str(), iface.size());
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) fail("SIOCGIFINDEX");
  if (options.fd) {
    const int on = 1;
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) < 0)
      fail("CAN_RAW_FD_FRAMES");
  }
  if (!options.filters.empty()) {
    std::vector<can_filter> f;
    f.reserve(options.filters.size());
    for (const auto& x : options.filters) f.push_back({x.id, x.mask});
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, f.data(),
                     static_cast<socklen_t>(f.size() * sizeof(can_filter))) < 0)
      fail("CAN_RAW_FILTER");
  }
  if (options.error_frames) {
    const can_err_mask_t mask = CAN_ERR_MASK;
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask) < 0)
      fail("CAN_RAW_ERR_FILTER");
  }
  if (options.receive_own) {
    const int on = 1;
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &on, sizeof on) < 0)
      fail("CAN_RAW_RECV_OWN_MSGS");
  }
  if (options.rcvbuf_bytes > 0) {
    // SO_RCVBUFFORCE (root) exceeds rmem_max; fall back to SO_RCVBUF, capped by the kernel.
    if (::setsockopt(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &options.rcvbuf_bytes, sizeof(int)) < 0 &&
        ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &options.rcvbuf_bytes, sizeof(int)) < 0)
      fail("SO_RCVBUF");
  }
  const int on = 1;
  if (::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on) < 0) fail("SO_TIMESTAMPNS");
  if (::setsockopt(fd_, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on) < 0) fail("SO_RXQ_OVFL");
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) fail("bind");
}

SocketCanTransport::~SocketCanTransport() {
  if (fd_ >= 0) ::close(fd_);
}

int SocketCanTransport::rcvbufBytes() const {
  int v = 0;
  socklen_t len = sizeof v;
  ::getsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &v, &len);
  return v;
}

SendStatus SocketCanTransport::send(const Frame& frame) {
  if (frame.fd && !options_.fd) return SendStatus::kTooLong;
  if (frame.len > (frame.fd ? kFdMaxLen : kClassicMaxLen)) return SendStatus::kTooLong;
  canfd_frame raw{};
  raw.can_id = frame.id & (frame.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  if (frame.extended) raw.can_id |= CAN_EFF_FLAG;
  // An error frame (as can-utils' canerrsim injects on vcan): the class bits with CAN_ERR_FLAG.
  if (frame.error) raw.can_id = (frame.id & CAN_ERR_MASK) | CAN_ERR_FLAG;
  if (frame.rtr) raw.can_id |= CAN_RTR_FLAG;
  raw.len = frame.len;
  if (frame.fd && frame.brs) raw.flags = CANFD_BRS;
  std::memcpy(raw.data, frame.data.data(), frame.len);
  const std::size_t size = frame.fd ? CANFD_MTU : CAN_MTU;
  const auto deadline = std::chrono::steady_clock::now() + options_.enobufs_wait;
  for (;;) {
    const ssize_t n = ::write(fd_, &raw, size);
    if (n == static_cast<ssize_t>(size)) {
      ++stats_.sent;
      return SendStatus::kOk;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno == ENOBUFS) {
      const auto left = deadline - std::chrono::steady_clock::now();
      if (left > std::chrono::nanoseconds::zero() && pollFor(fd_, POLLOUT, left) > 0) continue;
      ++stats_.buffer_full;
      return SendStatus::kBufferFull;
    }
    if (n < 0 && errno == ENETDOWN) {
      ++stats_.network_down;
      return SendStatus::kNetworkDown;
    }
    throw TransportError(iface_, "write", n < 0 ? errno : EIO);
  }
}

ReceiveStatus SocketCanTransport::receive(Frame& out, std::chrono::nanoseconds timeout) {
  const int r = pollFor(fd_, POLLIN, timeout);
  if (r == 0) return ReceiveStatus::kTimeout;
  if (r < 0) throw TransportError(iface_, "poll", errno);
  canfd_frame raw{};
  iovec iov{&raw, sizeof raw};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t))];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof control;
  ssize_t n;
  do {
    n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
  } while (n < 0 && errno == EINTR);
  if (n < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK) return ReceiveStatus::kTimeout;
    if (errno == ENETDOWN) {
      ++stats_.network_down;
      return ReceiveStatus::kNetworkDown;
    }
    throw TransportError(iface_, "recvmsg", errno);
  }
  if (n != static_cast<ssize_t>(CAN_MTU) && n != static_cast<ssize_t>(CANFD_MTU)) {
    throw TransportError(iface_, "recvmsg (unexpected frame size " + std::to_string(n) + ")",
                         EPROTO);
  }
  out = Frame{};
  out.fd = n == static_cast<ssize_t>(CANFD_MTU);
  out.extended = (raw.can_id & CAN_EFF_FLAG) != 0;
  out.rtr = (raw.can_id & CAN_RTR_FLAG) != 0;
  out.error = (raw.can_id & CAN_ERR_FLAG) != 0;
  out.id = raw.can_id & (out.extended || out.error ? CAN_EFF_MASK : CAN_SFF_MASK);
  out.len = raw.len;
  out.brs = out.fd && (raw.flags & CANFD_BRS) != 0;
  std::memcpy(out.data.data(), raw.data, std::min<std::size_t>(raw.len, kFdMaxLen));
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SO_TIMESTAMPNS) {
      timespec ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      out.timestamp_ns = static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
    } else if (c->cmsg_type == SO_RXQ_OVFL) {
      std::uint32_t ovfl = 0;
      std::memcpy(&ovfl, CMSG_DATA(c), sizeof ovfl);
      stats_.kernel_drops += ovfl - last_ovfl_;  // cumulative, wraps modulo 2^32
      last_ovfl_ = ovfl;
    }
  }
  ++stats_.received;
  if (out.error) ++stats_.error_frames;
  return ReceiveStatus::kFrame;
}

ErrorFrameInfo decodeErrorFrame(const Frame& f) {
  ErrorFrameInfo e;
  const std::uint32_t cls = f.id;
  e.tx_timeout = (cls & CAN_ERR_TX_TIMEOUT) != 0;
  e.lost_arbitration = (cls & CAN_ERR_LOSTARB) != 0;
  e.controller = (cls & CAN_ERR_CRTL) != 0;
  e.protocol = (cls & CAN_ERR_PROT) != 0;
  e.transceiver = (cls & CAN_ERR_TRX) != 0;
  e.no_ack = (cls & CAN_ERR_ACK) != 0;
  e.bus_off = (cls & CAN_ERR_BUSOFF) != 0;
  e.bus_error = (cls & CAN_ERR_BUSERROR) != 0;
  e.restarted = (cls & CAN_ERR_RESTARTED) != 0;
  if (e.controller && f.len >= 2) {
    const std::uint8_t c = f.data[1];
    e.rx_overflow = (c & CAN_ERR_CRTL_RX_OVERFLOW) != 0;
    e.tx_overflow = (c & CAN_ERR_CRTL_TX_OVERFLOW) != 0;
    e.warning = (c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0;
    e.passive = (c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0;
    e.active = (c & CAN_ERR_CRTL_ACTIVE) != 0;
  }
  if (f.len >= 8) {
    e.tx_error_count = f.data[6];
    e.rx_error_count = f.data[7];
  }
  return e;
}

std::string ErrorFrameInfo::describe() const {
  std::string s;
  auto add = [&](bool b, const char* what) {
    if (b) s += (s.empty() ? "" : ", ") + std::string(what);
  };
  add(tx_timeout, "TX timeout");
  add(lost_arbitration, "lost arbitration");
  add(controller, "controller problem");
  add(rx_overflow, "RX overflow");
  add(tx_overflow, "TX overflow");
  add(warning, "error warning");
  add(passive, "error passive");
  add(protocol, "protocol violation");
  add(transceiver, "transceiver");
  add(no_ack, "no ACK");
  add(bus_off, "bus off");
  add(bus_error, "bus error");
  add(restarted, "restarted");
  add(active, "error active");
  return s.empty() ? "no error class set" : s;
}

std::optional<BusState> busStateOf(const ErrorFrameInfo& e) {
  if (e.bus_off) return BusState::kBusOff;
  if (e.restarted || e.active) return BusState::kActive;
  if (e.passive) return BusState::kPassive;
  if (e.warning) return BusState::kWarning;
  return std::nullopt;
}

}  // namespace stewart::can
