// Pure encode/decode of the rig's frames (no I/O). Every decoder checks identifier, frame type
// and length and returns a CodecError for anything else; every encoder checks its ranges.
#pragma once

#include "stewart/can/frame.hpp"
#include "stewart/can/messages.hpp"

namespace stewart::can {

/// Lower-case names, as in vectors/*.json: "download", "upload", "upload_reply", ...
const char* toString(SdoKind kind);
/// CiA 301's text of an SDO abort code ("?" for one this project does not use).
const char* sdoAbortText(std::uint32_t code);
/// "nmt", "sync", "emcy", "heartbeat", "tpdo1", "rpdo1", "tpdo2" or "sdo".
const char* kindName(const Message& m);

/// A little-endian 32-bit field of a frame's data from byte `at` (CANopen's byte order); the
/// caller checks that `at + 4 <= f.len`.
std::uint32_t getLe32(const Frame& f, std::size_t at);
void putLe32(Frame& f, std::size_t at, std::uint32_t v);

Result<Frame> encode(const Nmt& m);
Result<Frame> encode(const Sync& m);
Result<Frame> encode(const Emcy& m);
Result<Frame> encode(const Heartbeat& m);
Result<Frame> encode(const Tpdo1& m);
Result<Frame> encode(const Rpdo1& m);
Result<Frame> encode(const Tpdo2& m, bool fd = false);
Result<Frame> encode(const Sdo& m);
Result<Frame> encode(const Message& m);

Result<Nmt> decodeNmt(const Frame& f);
Result<Sync> decodeSync(const Frame& f);
Result<Emcy> decodeEmcy(const Frame& f);
Result<Heartbeat> decodeHeartbeat(const Frame& f);
Result<Tpdo1> decodeTpdo1(const Frame& f);
Result<Rpdo1> decodeRpdo1(const Frame& f);
/// TPDO2 may come as a classic or (on a CAN FD rig) an FD frame.
Result<Tpdo2> decodeTpdo2(const Frame& f);
Result<Sdo> decodeSdo(const Frame& f);

/// Dispatches on the COB-ID. PDOs, SYNC, EMCY, SDO, NMT and heartbeats must be classic data
/// frames with 11-bit ids (TPDO2 may be FD).
Result<Message> decode(const Frame& f);

}  // namespace stewart::can
