// Encoders and decoders of can_protocol/spec.md; little-endian, range-checked, no I/O.
#include "stewart/can/codec.hpp"

#include <iterator>
#include <optional>

#include "stewart/can/cia402.hpp"

namespace stewart::can {
namespace {

void put16(Frame& f, std::size_t at, std::uint16_t v) {
  f.data[at] = static_cast<std::uint8_t>(v);
  f.data[at + 1] = static_cast<std::uint8_t>(v >> 8);
}
std::uint16_t get16(const Frame& f, std::size_t at) {
  return static_cast<std::uint16_t>(f.data[at] | (f.data[at + 1] << 8));
}

Frame make(std::uint32_t id, std::uint8_t len) {
  Frame f;
  f.id = id;
  f.len = len;
  return f;
}

bool driveNode(std::uint8_t n) {
  return n >= 1 && n <= 127;
}

/// Common checks of a classic data frame with an 11-bit id and an exact length.
std::optional<CodecError> checkClassic(const Frame& f, std::uint8_t len, bool fd_allowed = false) {
  if (f.error) return CodecError::kErrorFrame;
  if (f.extended) return CodecError::kExtendedId;
  if (f.fd && !fd_allowed) return CodecError::kFdFrame;
  if (f.rtr) return CodecError::kRemoteFrame;
  if (f.len != len) return CodecError::kWrongLength;
  return std::nullopt;
}

/// Node of a frame whose id is `base` + node, node 1..127 (`allow_master`: 127 included).
std::optional<std::uint8_t> nodeOf(const Frame& f, std::uint32_t base) {
  if (f.id <= base || f.id > base + 127) return std::nullopt;
  return static_cast<std::uint8_t>(f.id - base);
}

bool validNmtCommand(std::uint8_t c) {
  return c == 0x01 || c == 0x02 || c == 0x80 || c == 0x81 || c == 0x82;
}
bool validNmtState(std::uint8_t s) {
  return s == 0x00 || s == 0x04 || s == 0x05 || s == 0x7F;
}

}  // namespace

std::uint32_t getLe32(const Frame& f, std::size_t at) {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(f.data[at + i]) << (8 * i);
  return v;
}
void putLe32(Frame& f, std::size_t at, std::uint32_t v) {
  for (std::size_t i = 0; i < 4; ++i) f.data[at + i] = static_cast<std::uint8_t>(v >> (8 * i));
}

const char* toString(CodecError e) {
  switch (e) {
    case CodecError::kWrongLength: return "wrong length";
    case CodecError::kRemoteFrame: return "remote (RTR) frame";
    case CodecError::kExtendedId: return "extended (29-bit) identifier";
    case CodecError::kFdFrame: return "CAN FD frame where a classic frame is expected";
    case CodecError::kErrorFrame: return "error frame";
    case CodecError::kUnknownCobId: return "unknown COB-ID";
    case CodecError::kBadNode: return "node id out of range";
    case CodecError::kOutOfRange: return "field out of range";
    case CodecError::kBadCommand: return "unknown command specifier";
    case CodecError::kUnsupported: return "not supported by the rig";
  }
  return "unknown codec error";
}

const char* sdoAbortText(std::uint32_t code) {
  namespace a = sdo_abort;
  switch (code) {
    case a::kBadCommand: return "command specifier not valid or unknown";
    case a::kReadOnly: return "attempt to write a read only object";
    case a::kNoObject: return "object does not exist in the object dictionary";
    case a::kCannotMap: return "object cannot be mapped to the PDO";
    case a::kMappingTooLong:
      return "the number and length of the objects to be mapped would exceed the PDO length";
    case a::kLengthMismatch:
      return "data type does not match, length of service parameter does not match";
    case a::kLengthTooHigh: return "data type does not match, length of service parameter too high";
    case a::kLengthTooLow: return "data type does not match, length of service parameter too low";
    case a::kNoSubindex: return "sub-index does not exist";
    case a::kValueRange: return "invalid value for parameter";
    case a::kValueTooLow: return "value of parameter written too low";
    case a::kWrongState: return "data cannot be transferred because of the present device state";
    case 0x06010000: return "unsupported access to an object";
    default: return "?";
  }
}

const char* toString(SdoKind kind) {
  switch (kind) {
    case SdoKind::kDownload: return "download";
    case SdoKind::kUpload: return "upload";
    case SdoKind::kUploadReply: return "upload_reply";
    case SdoKind::kDownloadAck: return "download_ack";
    case SdoKind::kAbort: return "abort";
  }
  return "unknown";
}

const char* kindName(const Message& m) {
  static constexpr const char* kNames[] = {"nmt",   "sync",  "emcy",  "heartbeat",
                                           "tpdo1", "rpdo1", "tpdo2", "sdo"};
  static_assert(std::variant_size_v<Message> == std::size(kNames));
  return kNames[m.index()];
}

namespace cia402 {
const char* toString(State s) {
  switch (s) {
    case State::kNotReadyToSwitchOn: return "not ready to switch on";
    case State::kSwitchOnDisabled: return "switch on disabled";
    case State::kReadyToSwitchOn: return "ready to switch on";
    case State::kSwitchedOn: return "switched on";
    case State::kOperationEnabled: return "operation enabled";
    case State::kQuickStopActive: return "quick stop active";
    case State::kFaultReactionActive: return "fault reaction active";
    case State::kFault: return "fault";
  }
  return "unknown";
}
}  // namespace cia402

Result<Frame> encode(const Nmt& m) {
  if (m.node > 127) return CodecError::kBadNode;
  if (!validNmtCommand(static_cast<std::uint8_t>(m.command))) return CodecError::kBadCommand;
  Frame f = make(cob::kNmt, 2);
  f.data[0] = static_cast<std::uint8_t>(m.command);
  f.data[1] = m.node;
  return f;
}

Result<Frame> encode(const Sync& m) {
  if (m.counter < 1 || m.counter > kSyncCounterMax) return CodecError::kOutOfRange;
  Frame f = make(cob::kSync, 1);
  f.data[0] = m.counter;
  return f;
}

Result<Frame> encode(const Emcy& m) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  Frame f = make(cob::kEmcy + m.node, 8);
  put16(f, 0, m.error_code);
  f.data[2] = m.error_register;
  for (std::size_t i = 0; i < 5; ++i) f.data[3 + i] = m.vendor[i];
  return f;
}

Result<Frame> encode(const Heartbeat& m) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  if (!validNmtState(static_cast<std::uint8_t>(m.state))) return CodecError::kOutOfRange;
  Frame f = make(cob::kHeartbeat + m.node, 1);
  f.data[0] = static_cast<std::uint8_t>(m.state);
  return f;
}

Result<Frame> encode(const Tpdo1& m) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  Frame f = make(cob::kTpdo1 + m.node, 6);
  put16(f, 0, m.statusword);
  putLe32(f, 2, static_cast<std::uint32_t>(m.position));
  return f;
}

Result<Frame> encode(const Rpdo1& m) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  Frame f = make(cob::kRpdo1 + m.node, 4);
  put16(f, 0, m.controlword);
  put16(f, 2, static_cast<std::uint16_t>(m.target_force));
  return f;
}

Result<Frame> encode(const Tpdo2& m, bool fd) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  Frame f = make(cob::kTpdo2 + m.node, 6);
  f.fd = fd;
  f.brs = fd;
  putLe32(f, 0, static_cast<std::uint32_t>(m.velocity));
  put16(f, 4, static_cast<std::uint16_t>(m.force));
  return f;
}

Result<Frame> encode(const Sdo& m) {
  if (!driveNode(m.node)) return CodecError::kBadNode;
  Frame f = make((m.to_server ? cob::kSdoRequest : cob::kSdoResponse) + m.node, 8);
  const bool sized = m.kind == SdoKind::kDownload || m.kind == SdoKind::kUploadReply;
  if (sized && (m.size < 1 || m.size > 4)) return CodecError::kOutOfRange;
  if (!sized && m.size != 0) return CodecError::kOutOfRange;
  if (sized && m.size < 4 && (m.value >> (8 * m.size)) != 0) return CodecError::kOutOfRange;
  // Requests are downloads, uploads or aborts; responses are replies, acks or aborts.
  const bool request_kind = m.kind == SdoKind::kDownload || m.kind == SdoKind::kUpload;
  const bool response_kind = m.kind == SdoKind::kUploadReply || m.kind == SdoKind::kDownloadAck;
  if ((m.to_server && response_kind) || (!m.to_server && request_kind)) {
    return CodecError::kBadCommand;
  }
  const auto n_unused = static_cast<std::uint8_t>((4 - m.size) << 2);
  switch (m.kind) {
    case SdoKind::kDownload: f.data[0] = static_cast<std::uint8_t>(0x23 | n_unused); break;
    case SdoKind::kUpload: f.data[0] = 0x40; break;
    case SdoKind::kUploadReply: f.data[0] = static_cast<std::uint8_t>(0x43 | n_unused); break;
    case SdoKind::kDownloadAck: f.data[0] = 0x60; break;
    case SdoKind::kAbort: f.data[0] = 0x80; break;
  }
  put16(f, 1, m.index);
  f.data[3] = m.subindex;
  putLe32(f, 4, (m.kind == SdoKind::kUpload || m.kind == SdoKind::kDownloadAck) ? 0 : m.value);
  return f;
}

Result<Frame> encode(const Message& m) {
  return std::visit([](const auto& msg) { return encode(msg); }, m);
}

Result<Nmt> decodeNmt(const Frame& f) {
  if (auto e = checkClassic(f, 2)) return *e;
  if (f.id != cob::kNmt) return CodecError::kUnknownCobId;
  if (!validNmtCommand(f.data[0])) return CodecError::kBadCommand;
  if (f.data[1] > 127) return CodecError::kBadNode;
  return Nmt{static_cast<NmtCommand>(f.data[0]), f.data[1]};
}

Result<Sync> decodeSync(const Frame& f) {
  if (auto e = checkClassic(f, 1)) return *e;
  if (f.id != cob::kSync) return CodecError::kUnknownCobId;
  if (f.data[0] < 1 || f.data[0] > kSyncCounterMax) return CodecError::kOutOfRange;
  return Sync{f.data[0]};
}

Result<Emcy> decodeEmcy(const Frame& f) {
  if (auto e = checkClassic(f, 8)) return *e;
  const auto n = nodeOf(f, cob::kEmcy);
  if (!n) return CodecError::kUnknownCobId;
  Emcy m;
  m.node = *n;
  m.error_code = get16(f, 0);
  m.error_register = f.data[2];
  for (std::size_t i = 0; i < 5; ++i) m.vendor[i] = f.data[3 + i];
  return m;
}

Result<Heartbeat> decodeHeartbeat(const Frame& f) {
  if (auto e = checkClassic(f, 1)) return *e;
  const auto n = nodeOf(f, cob::kHeartbeat);
  if (!n) return CodecError::kUnknownCobId;
  if (!validNmtState(f.data[0])) return CodecError::kOutOfRange;
  return Heartbeat{*n, static_cast<NmtState>(f.data[0])};
}

Result<Tpdo1> decodeTpdo1(const Frame& f) {
  if (auto e = checkClassic(f, 6)) return *e;
  const auto n = nodeOf(f, cob::kTpdo1);
  if (!n) return CodecError::kUnknownCobId;
  return Tpdo1{*n, get16(f, 0), static_cast<std::int32_t>(getLe32(f, 2))};
}

Result<Rpdo1> decodeRpdo1(const Frame& f) {
  if (auto e = checkClassic(f, 4)) return *e;
  const auto n = nodeOf(f, cob::kRpdo1);
  if (!n) return CodecError::kUnknownCobId;
  return Rpdo1{*n, get16(f, 0), static_cast<std::int16_t>(get16(f, 2))};
}

Result<Tpdo2> decodeTpdo2(const Frame& f) {
  if (auto e = checkClassic(f, 6, /*fd_allowed=*/true)) return *e;
  const auto n = nodeOf(f, cob::kTpdo2);
  if (!n) return CodecError::kUnknownCobId;
  return Tpdo2{*n, static_cast<std::int32_t>(getLe32(f, 0)),
               static_cast<std::int16_t>(get16(f, 4))};
}

Result<Sdo> decodeSdo(const Frame& f) {
  if (auto e = checkClassic(f, 8)) return *e;
  Sdo m;
  if (auto n = nodeOf(f, cob::kSdoRequest)) {
    m.node = *n;
    m.to_server = true;
  } else if (auto r = nodeOf(f, cob::kSdoResponse)) {
    m.node = *r;
    m.to_server = false;
  } else {
    return CodecError::kUnknownCobId;
  }
  const std::uint8_t cs = f.data[0];
  m.index = get16(f, 1);
  m.subindex = f.data[3];
  const std::uint32_t payload = getLe32(f, 4);
  const std::uint8_t ccs = cs >> 5;  // client/server command specifier
  if (cs == 0x80) {
    m.kind = SdoKind::kAbort;
    m.value = payload;
    return m;
  }
  const bool expedited = (cs & 0x02) != 0, size_indicated = (cs & 0x01) != 0;
  if (m.to_server) {
    if (ccs == 1) {  // initiate download
      if (!expedited) return CodecError::kUnsupported;
      if (!size_indicated || (cs & 0x10) != 0) return CodecError::kBadCommand;
      m.kind = SdoKind::kDownload;
    } else if (ccs == 2) {  // initiate upload
      if ((cs & 0x1F) != 0) return CodecError::kBadCommand;
      if (payload != 0) return CodecError::kOutOfRange;  // reserved bytes must be zero
      m.kind = SdoKind::kUpload;
      return m;
    } else if (ccs == 0 || ccs == 3 || ccs == 5 || ccs == 6) {
      return CodecError::kUnsupported;  // segment or block transfers
    } else {
      return CodecError::kBadCommand;
    }
  } else {
    if (ccs == 2) {  // initiate upload response
      if (!expedited) return CodecError::kUnsupported;
      if (!size_indicated || (cs & 0x10) != 0) return CodecError::kBadCommand;
      m.kind = SdoKind::kUploadReply;
    } else if (ccs == 3) {  // initiate download response
      if (cs != 0x60) return CodecError::kBadCommand;
      if (payload != 0) return CodecError::kOutOfRange;  // reserved bytes must be zero
      m.kind = SdoKind::kDownloadAck;
      return m;
    } else if (ccs == 0 || ccs == 1 || ccs == 5 || ccs == 6) {
      return CodecError::kUnsupported;
    } else {
      return CodecError::kBadCommand;
    }
  }
  m.size = static_cast<std::uint8_t>(4 - ((cs >> 2) & 0x03));
  m.value = m.size == 4 ? payload : payload & ((1u << (8 * m.size)) - 1u);
  if (m.value != payload) return CodecError::kOutOfRange;  // unused bytes must be zero
  return m;
}

namespace {
template <class T>
Result<Message> lift(const Result<T>& r) {
  if (!r) return r.error();
  return Message{r.value()};
}
}  // namespace

Result<Message> decode(const Frame& f) {
  if (f.error) return CodecError::kErrorFrame;
  if (f.extended) return CodecError::kExtendedId;
  const std::uint32_t id = f.id;
  if (id == cob::kNmt) return lift(decodeNmt(f));
  if (id == cob::kSync) return lift(decodeSync(f));
  if (id > cob::kEmcy && id <= cob::kEmcy + 127) return lift(decodeEmcy(f));
  if (id > cob::kTpdo1 && id <= cob::kTpdo1 + 127) return lift(decodeTpdo1(f));
  if (id > cob::kRpdo1 && id <= cob::kRpdo1 + 127) return lift(decodeRpdo1(f));
  if (id > cob::kTpdo2 && id <= cob::kTpdo2 + 127) return lift(decodeTpdo2(f));
  if ((id > cob::kSdoResponse && id <= cob::kSdoResponse + 127) ||
      (id > cob::kSdoRequest && id <= cob::kSdoRequest + 127))
    return lift(decodeSdo(f));
  if (id > cob::kHeartbeat && id <= cob::kHeartbeat + 127) return lift(decodeHeartbeat(f));
  return CodecError::kUnknownCobId;
}

}  // namespace stewart::can
