// The drive's objects, as can_protocol/drive.eds lists them (tests/python/test_plant_od.py
// compares this table with the EDS through `stewart-plant --dump-od`).
#include "stewart/drive/object_dictionary.hpp"

#include <algorithm>
#include <cassert>
#include <utility>

namespace stewart::drive {
namespace {

struct Def {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint8_t size;
  bool is_signed;
  Access access;
  bool mappable;
  std::uint32_t value;
  bool plus_node;  ///< the EDS default is $NODEID + value
  const char* name;
};

constexpr Access RO = Access::kRo, RW = Access::kRw, RWW = Access::kRww;
constexpr const char* kMappedNames[kMaxMapped] = {"Mapped object 1", "Mapped object 2",
                                                  "Mapped object 3", "Mapped object 4"};

constexpr Def kDefs[] = {
    {0x1000, 0, 4, false, RO, false, obj::kDeviceTypeValue, false, "Device type"},
    {0x1001, 0, 1, false, RO, false, 0, false, "Error register"},
    {0x1006, 0, 4, false, RW, false, 2000, false, "Communication cycle period"},
    {0x1016, 0, 1, false, RO, false, 1, false, "Highest sub-index supported"},
    {0x1016, 1, 4, false, RW, false, 0x007F00C8, false, "Consumer heartbeat time 1"},
    {0x1017, 0, 2, false, RW, false, 100, false, "Producer heartbeat time"},
    {0x1018, 0, 1, false, RO, false, 4, false, "Highest sub-index supported"},
    {0x1018, 1, 4, false, RO, false, obj::kVendorId, false, "Vendor-ID"},
    {0x1018, 2, 4, false, RO, false, obj::kProductCode, false, "Product code"},
    {0x1018, 3, 4, false, RO, false, obj::kRevision, false, "Revision number"},
    {0x1018, 4, 4, false, RO, false, obj::kSerialBase, true, "Serial number"},
    {0x1019, 0, 1, false, RW, false, 240, false, "Synchronous counter overflow value"},
    {0x6007, 0, 2, true, RW, false, 3, false, "Abort connection option code"},
    {0x603F, 0, 2, false, RO, false, 0, false, "Error code"},
    {0x6040, 0, 2, false, RWW, true, 0, false, "Controlword"},
    {0x6041, 0, 2, false, RO, true, 0, false, "Statusword"},
    {0x605A, 0, 2, true, RW, false, 2, false, "Quick stop option code"},
    {0x605E, 0, 2, true, RW, false, 2, false, "Fault reaction option code"},
    {0x6060, 0, 1, true, RW, false, obj::kModeCst, false, "Modes of operation"},
    {0x6061, 0, 1, true, RO, false, obj::kModeCst, false, "Modes of operation display"},
    {0x6064, 0, 4, true, RO, true, 0, false, "Position actual value"},
    {0x606C, 0, 4, true, RO, true, 0, false, "Velocity actual value"},
    {0x6071, 0, 2, true, RWW, true, 0, false, "Target torque"},
    {0x6072, 0, 2, false, RW, false, 3000, false, "Max torque"},
    {0x6076, 0, 4, false, RW, false, 500000, false, "Motor rated torque"},
    {0x6077, 0, 2, true, RO, true, 0, false, "Torque actual value"},
    {0x607D, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x607D, 1, 4, true, RW, false, 100000, false, "Min position limit"},
    {0x607D, 2, 4, true, RW, false, 4900000, false, "Max position limit"},
    {0x6085, 0, 4, false, RW, false, 10000000, false, "Quick stop deceleration"},
    // The emulated actuator's scaling (CiA 402 factor group), fixed by its mechanics: an
    // encoder on the motor, no gearbox, a screw of 1 mm lead; the feed is in µm, so 0x6064
    // counts (1000 µm / 0x608F:1) per increment. The plant sets 0x608F:1 from the rig file's
    // drive.encoder_resolution_m (DriveSettings); the EDS gives the default rig's.
    {0x608F, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x608F, 1, 4, false, RO, false, 10000, false, "Encoder increments"},
    {0x608F, 2, 4, false, RO, false, 1, false, "Motor revolutions"},
    {0x6091, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x6091, 1, 4, false, RO, false, 1, false, "Motor revolutions"},
    {0x6091, 2, 4, false, RO, false, 1, false, "Shaft revolutions"},
    {0x6092, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x6092, 1, 4, false, RO, false, 1000, false, "Feed"},
    {0x6092, 2, 4, false, RO, false, 1, false, "Shaft revolutions"},
    {0x6502, 0, 4, false, RO, false, obj::kSupportedModes, false, "Supported drive modes"},
};

// The PDO records at power-on: the predefined connection set of CiA 301 (RPDOn 0x100 n + 0x100
// + $NODEID, TPDOn 0x100 n + 0x80 + $NODEID, all valid, transmission type 255: event-driven),
// with the mappings a CiA 402 drive ships (controlword or statusword first; CiA 402-3's
// predefined mappings, restricted to the objects this drive has). Not the rig's
// configuration: the master writes that (spec.md, "Boot sequence").
struct PdoDefault {
  std::uint32_t entries[kMaxMapped];
  std::uint8_t count;
};
constexpr PdoDefault kRpdoDefaults[kPdos] = {
    {{0x60400010}, 1},
    {{0x60400010, 0x60710010}, 2},
    {{0x60400010, 0x60710010}, 2},
    {{0x60400010, 0x60710010}, 2},
};
constexpr PdoDefault kTpdoDefaults[kPdos] = {
    {{0x60410010}, 1},
    {{0x60410010, 0x60640020}, 2},
    {{0x60410010, 0x60770010}, 2},
    {{0x60410010, 0x606C0020}, 2},
};
constexpr std::size_t kPdoEntries = kPdos * (3 + 1 + kMaxMapped) + kPdos * (5 + 1 + kMaxMapped);
static_assert(std::size(kDefs) + kPdoEntries <= ObjectDictionary::kEntries);

}  // namespace

ObjectDictionary::ObjectDictionary(std::uint8_t node) : node_(node) {
  auto add = [&](const Def& d) {
    OdEntry& e = entries_[count_++];
    e.index = d.index;
    e.sub = d.sub;
    e.size = d.size;
    e.is_signed = d.is_signed;
    e.access = d.access;
    e.pdo_mappable = d.mappable;
    e.default_value = d.value + (d.plus_node ? node : 0u);
    e.name = d.name;
  };
  for (const Def& d : kDefs) add(d);
  // One PDO's records: communication (COB-ID default cob + $NODEID, type 255; a TPDO also has
  // the inhibit time :3 and the event timer :5) and mapping.
  auto addPdo = [&](std::uint16_t comm, std::uint32_t cob, bool transmit, const PdoDefault& m) {
    add({comm, 0, 1, false, RO, false, transmit ? 5u : 2u, false, "Highest sub-index supported"});
    add({comm, 1, 4, false, RW, false, cob, true,
         transmit ? "COB-ID used by TPDO" : "COB-ID used by RPDO"});
    add({comm, 2, 1, false, RW, false, 255, false, "Transmission type"});
    if (transmit) {
      add({comm, 3, 2, false, RW, false, 0, false, "Inhibit time"});
      add({comm, 5, 2, false, RW, false, 0, false, "Event timer"});
    }
    const auto map = static_cast<std::uint16_t>(comm + 0x200);
    add({map, 0, 1, false, RW, false, m.count, false, "Number of mapped objects"});
    for (std::uint8_t i = 0; i < kMaxMapped; ++i)
      add({map, static_cast<std::uint8_t>(i + 1), 4, false, RW, false, m.entries[i], false,
           kMappedNames[i]});
  };
  for (std::uint16_t k = 0; k < kPdos; ++k) {
    addPdo(static_cast<std::uint16_t>(obj::kRpdoComm + k), 0x200 + 0x100u * k, false,
           kRpdoDefaults[k]);
    addPdo(static_cast<std::uint16_t>(obj::kTpdoComm + k), 0x180 + 0x100u * k, true,
           kTpdoDefaults[k]);
  }
  std::sort(entries_.begin(), entries_.begin() + static_cast<std::ptrdiff_t>(count_),
            [](const OdEntry& a, const OdEntry& b) {
              return a.index != b.index ? a.index < b.index : a.sub < b.sub;
            });
  static_assert(kEntries < 255 && kSlots > kEntries);
  for (std::size_t i = 0; i < count_; ++i) {
    std::size_t s = slotOf(entries_[i].index, entries_[i].sub);
    while (slots_[s] != 0) s = (s + 1) % kSlots;
    slots_[s] = static_cast<std::uint8_t>(i + 1);
  }
  resetAll();
}

std::size_t ObjectDictionary::slotOf(std::uint16_t index, std::uint8_t sub) {
  // Fibonacci hashing of the 24-bit key: its top 8 bits.
  const std::uint32_t key = (std::uint32_t{index} << 8) | sub;
  return static_cast<std::size_t>((key * 2654435769u) >> 24);
}

OdEntry* ObjectDictionary::find(std::uint16_t index, std::uint8_t sub) {
  for (std::size_t s = slotOf(index, sub);; s = (s + 1) % kSlots) {
    const std::uint8_t at = slots_[s];
    if (at == 0) return nullptr;
    OdEntry& e = entries_[at - 1u];
    if (e.index == index && e.sub == sub) return &e;
  }
}

const OdEntry* ObjectDictionary::find(std::uint16_t index, std::uint8_t sub) const {
  return const_cast<ObjectDictionary*>(this)->find(index, sub);
}

bool ObjectDictionary::hasIndex(std::uint16_t index) const {
  return find(index, 0) != nullptr;  // every object here has a sub-index 0
}

std::uint32_t ObjectDictionary::get(std::uint16_t index, std::uint8_t sub) const {
  const OdEntry* e = find(index, sub);
  assert(e && "object not in the dictionary");
  return e ? e->value : 0;
}

std::int32_t ObjectDictionary::getSigned(std::uint16_t index, std::uint8_t sub) const {
  const OdEntry* e = find(index, sub);
  assert(e && "object not in the dictionary");
  if (!e) return 0;
  switch (e->size) {
    case 1: return static_cast<std::int8_t>(e->value & 0xFF);
    case 2: return static_cast<std::int16_t>(e->value & 0xFFFF);
    default: return static_cast<std::int32_t>(e->value);
  }
}

void ObjectDictionary::set(std::uint16_t index, std::uint8_t sub, std::uint32_t value) {
  OdEntry* e = find(index, sub);
  assert(e && "object not in the dictionary");
  if (!e) return;
  const std::uint32_t mask = e->size >= 4 ? 0xFFFFFFFFu : (1u << (8 * e->size)) - 1u;
  e->value = value & mask;
}

void ObjectDictionary::setDefault(std::uint16_t index, std::uint8_t sub, std::uint32_t value) {
  OdEntry* e = find(index, sub);
  assert(e && "object not in the dictionary");
  if (!e) return;
  e->default_value = value;
  e->value = value;
}

void ObjectDictionary::resetCommunication() {
  for (std::size_t i = 0; i < count_; ++i)
    if (entries_[i].index < 0x2000) entries_[i].value = entries_[i].default_value;
}

void ObjectDictionary::resetAll() {
  for (std::size_t i = 0; i < count_; ++i) entries_[i].value = entries_[i].default_value;
}

}  // namespace stewart::drive
