// stewart-can-codec: the C++ codec as a command, so that other implementations (cantools, the
// Python codec) can be checked against frames this codec made, and frames can be inspected.
//   stewart-can-codec encode KIND key=value ...   -> {"id": N, "data": "hex", "fd": bool}
//   stewart-can-codec decode ID HEX [--fd] [--rtr] [--ext]  -> {"kind": ..., fields} or error
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "stewart/can/codec.hpp"
#include "stewart/cli/cli.hpp"

namespace {

using namespace stewart::can;

using nlohmann::ordered_json;

[[noreturn]] void usage(const std::string& m) {
  stewart::cli::fail("stewart-can-codec", m);
}

long long num(const std::map<std::string, std::string>& kv, const std::string& k, long long dflt) {
  const auto it = kv.find(k);
  if (it == kv.end()) return dflt;
  char* end = nullptr;
  const long long v = std::strtoll(it->second.c_str(), &end, 0);
  if (end == it->second.c_str() || *end != '\0')
    usage(k + " expects an integer, got '" + it->second + "'");
  return v;
}

std::string hex(const Frame& f) {
  std::string s;
  char b[3];
  for (std::size_t i = 0; i < f.len; ++i) {
    std::snprintf(b, sizeof b, "%02x", f.data[i]);
    s += b;
  }
  return s;
}

template <class T>
T narrow(long long v, const char* key) {
  if (v < static_cast<long long>(std::numeric_limits<T>::min()) ||
      v > static_cast<long long>(std::numeric_limits<T>::max()))
    usage(std::string(key) + " out of range of its type");
  return static_cast<T>(v);
}

int encodeCmd(const std::string& kind, const std::vector<std::string>& fields) {
  std::map<std::string, std::string> kv;
  for (const std::string& a : fields) {
    const auto eq = a.find('=');
    if (eq == std::string::npos) usage("expected key=value, got '" + a + "'");
    kv[a.substr(0, eq)] = a.substr(eq + 1);
  }
  const auto node = narrow<std::uint8_t>(num(kv, "node", 1), "node");
  Result<Frame> r = CodecError::kUnknownCobId;
  if (kind == "nmt") {
    r = encode(Nmt{static_cast<NmtCommand>(narrow<std::uint8_t>(num(kv, "command", 1), "command")),
                   narrow<std::uint8_t>(num(kv, "node", 0), "node")});
  } else if (kind == "sync") {
    r = encode(Sync{narrow<std::uint8_t>(num(kv, "counter", 1), "counter")});
  } else if (kind == "emcy") {
    Emcy m{node,
           narrow<std::uint16_t>(num(kv, "error_code", 0), "error_code"),
           narrow<std::uint8_t>(num(kv, "error_register", 0), "error_register"),
           {}};
    const long long vendor = num(kv, "vendor", 0);
    for (int i = 0; i < 5; ++i) m.vendor[i] = static_cast<std::uint8_t>(vendor >> (8 * i));
    r = encode(m);
  } else if (kind == "heartbeat") {
    r = encode(
        Heartbeat{node, static_cast<NmtState>(narrow<std::uint8_t>(num(kv, "state", 0), "state"))});
  } else if (kind == "tpdo1") {
    r = encode(Tpdo1{node, narrow<std::uint16_t>(num(kv, "statusword", 0), "statusword"),
                     narrow<std::int32_t>(num(kv, "position", 0), "position")});
  } else if (kind == "rpdo1") {
    r = encode(Rpdo1{node, narrow<std::uint16_t>(num(kv, "controlword", 0), "controlword"),
                     narrow<std::int16_t>(num(kv, "target_force", 0), "target_force")});
  } else if (kind == "tpdo2") {
    r = encode(Tpdo2{node, narrow<std::int32_t>(num(kv, "velocity", 0), "velocity"),
                     narrow<std::int16_t>(num(kv, "force", 0), "force")},
               num(kv, "fd", 0) != 0);
  } else {
    usage("unknown KIND '" + kind + "'");
  }
  if (!r) {
    std::fprintf(stderr, "stewart-can-codec: error: cannot encode %s: %s\n", kind.c_str(),
                 toString(r.error()));
    return 1;
  }
  std::cout << ordered_json{{"id", r->id}, {"data", hex(*r)}, {"fd", r->fd}}.dump() << '\n';
  return 0;
}

struct DecodeArgs {
  std::string id, hex;
  bool fd = false, rtr = false, ext = false;
};

int decodeCmd(const DecodeArgs& a) {
  Frame f;
  char* end = nullptr;
  f.id = static_cast<std::uint32_t>(std::strtoul(a.id.c_str(), &end, 0));
  if (end == a.id.c_str() || *end != '\0') usage("bad ID '" + a.id + "'");
  const std::string h = a.hex == "-" ? "" : a.hex;
  if (h.size() % 2 != 0 || h.size() / 2 > kFdMaxLen) usage("HEX must be 0..64 bytes as hex digits");
  for (std::size_t i = 0; i < h.size() / 2; ++i) {
    const std::string byte = h.substr(2 * i, 2);  // kept alive: `end` points into it
    f.data[i] = static_cast<std::uint8_t>(std::strtoul(byte.c_str(), &end, 16));
    if (*end != '\0') usage("bad hex '" + h + "'");
  }
  f.len = static_cast<std::uint8_t>(h.size() / 2);
  f.fd = a.fd;
  f.rtr = a.rtr;
  f.extended = a.ext;
  const auto r = decode(f);
  if (!r) {
    std::cout << ordered_json{{"error", toString(r.error())}}.dump() << '\n';
    return 1;
  }
  std::visit(
      [](const auto& m) {
        using T = std::decay_t<decltype(m)>;
        ordered_json j;
        if constexpr (std::is_same_v<T, Nmt>) {
          j = {{"kind", "nmt"}, {"command", unsigned(m.command)}, {"node", unsigned(m.node)}};
        } else if constexpr (std::is_same_v<T, Sync>) {
          j = {{"kind", "sync"}, {"counter", unsigned(m.counter)}};
        } else if constexpr (std::is_same_v<T, Emcy>) {
          unsigned long long v = 0;
          for (int i = 0; i < 5; ++i) v |= static_cast<unsigned long long>(m.vendor[i]) << (8 * i);
          j = {{"kind", "emcy"},
               {"node", unsigned(m.node)},
               {"error_code", unsigned(m.error_code)},
               {"error_register", unsigned(m.error_register)},
               {"vendor", v}};
        } else if constexpr (std::is_same_v<T, Heartbeat>) {
          j = {{"kind", "heartbeat"}, {"node", unsigned(m.node)}, {"state", unsigned(m.state)}};
        } else if constexpr (std::is_same_v<T, Tpdo1>) {
          j = {{"kind", "tpdo1"},
               {"node", unsigned(m.node)},
               {"statusword", unsigned(m.statusword)},
               {"position", m.position}};
        } else if constexpr (std::is_same_v<T, Rpdo1>) {
          j = {{"kind", "rpdo1"},
               {"node", unsigned(m.node)},
               {"controlword", unsigned(m.controlword)},
               {"target_force", int(m.target_force)}};
        } else if constexpr (std::is_same_v<T, Tpdo2>) {
          j = {{"kind", "tpdo2"},
               {"node", unsigned(m.node)},
               {"velocity", m.velocity},
               {"force", int(m.force)}};
        } else {
          j = {{"kind", "sdo"},
               {"node", unsigned(m.node)},
               {"to_server", m.to_server},
               {"sdo", toString(m.kind)},
               {"index", unsigned(m.index)},
               {"subindex", unsigned(m.subindex)},
               {"value", m.value},
               {"size", unsigned(m.size)}};
        }
        std::cout << j.dump() << '\n';
      },
      *r);
  return 0;
}

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  CLI::App app{"The rig's C++ codec as a command: frames as JSON, for checking other codecs.",
               "stewart-can-codec"};
  stewart::cli::conventions(app,
                            "stewart-can-codec encode tpdo1 node=3 statusword=0x27 position=-5");
  app.require_subcommand(1);
  std::string kind;
  std::vector<std::string> fields;
  CLI::App* enc = app.add_subcommand("encode", "KIND key=value ...: the frame as {id, data, fd}");
  enc->add_option("kind", kind, "nmt|sync|emcy|heartbeat|tpdo1|rpdo1|tpdo2")->required();
  enc->add_option("fields", fields, "key=value (integers, 0x... allowed)");
  DecodeArgs d;
  CLI::App* dec = app.add_subcommand("decode", "ID HEX: the frame's message as JSON");
  dec->add_option("id", d.id, "COB-ID (0x... allowed)")->required();
  dec->add_option("hex", d.hex, "payload as hex digits ('-' for none)")->required();
  dec->add_flag("--fd", d.fd, "a CAN FD frame");
  dec->add_flag("--rtr", d.rtr, "a remote frame");
  dec->add_flag("--ext", d.ext, "a 29-bit identifier");
  stewart::cli::parse(app, argc, argv);
  return enc->parsed() ? encodeCmd(kind, fields) : decodeCmd(d);
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<>("stewart-can-codec", [&] { return mainBody(argc, argv); });
}
