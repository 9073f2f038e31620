// The drive's objects, as can_protocol/drive.eds lists them (tests/python/test_plant_od.py
// compares this table with the EDS through `stewart-plant --dump-od`).
#include "stewart/drive/object_dictionary.hpp"

#include <cassert>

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

constexpr Def kDefs[] = {
    {0x1000, 0, 4, false, RO, false, obj::kDeviceTypeValue, false, "Device type"},
    {0x1001, 0, 1, false, RO, false, 0, false, "Error register"},
    {0x1006, 0, 4, false, RW, false, 2000, false, "Communication cycle period"},
    {0x1016, 0, 1, false, RO, false, 1, false, "Highest sub-index supported"},
    {0x1016, 1, 4, false, RW, false, 0x007F00C8, false, "Consumer heartbeat time 1"},
    {0x1017, 0, 2, false, RW, false, 100, false, "Producer heartbeat time"},
    {0x1019, 0, 1, false, RW, false, 240, false, "Synchronous counter overflow value"},
    {0x1400, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x1400, 1, 4, false, RW, false, 0x200, true, "COB-ID used by RPDO"},
    {0x1400, 2, 1, false, RW, false, 1, false, "Transmission type"},
    {0x1600, 0, 1, false, RW, false, 2, false, "Number of mapped objects"},
    {0x1600, 1, 4, false, RW, false, 0x60400010, false, "Mapped object 1"},
    {0x1600, 2, 4, false, RW, false, 0x60710010, false, "Mapped object 2"},
    {0x1600, 3, 4, false, RW, false, 0, false, "Mapped object 3"},
    {0x1600, 4, 4, false, RW, false, 0, false, "Mapped object 4"},
    {0x1800, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x1800, 1, 4, false, RW, false, 0x180, true, "COB-ID used by TPDO"},
    {0x1800, 2, 1, false, RW, false, 1, false, "Transmission type"},
    {0x1801, 0, 1, false, RO, false, 2, false, "Highest sub-index supported"},
    {0x1801, 1, 4, false, RW, false, 0x80000280, true, "COB-ID used by TPDO"},
    {0x1801, 2, 1, false, RW, false, 1, false, "Transmission type"},
    {0x1A00, 0, 1, false, RW, false, 2, false, "Number of mapped objects"},
    {0x1A00, 1, 4, false, RW, false, 0x60410010, false, "Mapped object 1"},
    {0x1A00, 2, 4, false, RW, false, 0x60640020, false, "Mapped object 2"},
    {0x1A00, 3, 4, false, RW, false, 0, false, "Mapped object 3"},
    {0x1A00, 4, 4, false, RW, false, 0, false, "Mapped object 4"},
    {0x1A01, 0, 1, false, RW, false, 2, false, "Number of mapped objects"},
    {0x1A01, 1, 4, false, RW, false, 0x606C0020, false, "Mapped object 1"},
    {0x1A01, 2, 4, false, RW, false, 0x60770010, false, "Mapped object 2"},
    {0x1A01, 3, 4, false, RW, false, 0, false, "Mapped object 3"},
    {0x1A01, 4, 4, false, RW, false, 0, false, "Mapped object 4"},
    {0x6007, 0, 2, true, RW, false, 3, false, "Abort connection option code"},
    {0x603F, 0, 2, false, RO, false, 0, false, "Error code"},
    {0x6040, 0, 2, false, RWW, true, 0, false, "Controlword"},
    {0x6041, 0, 2, false, RO, true, 0, false, "Statusword"},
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
};
static_assert(std::size(kDefs) <= ObjectDictionary::kEntries);

}  // namespace

ObjectDictionary::ObjectDictionary(std::uint8_t node) : node_(node) {
  for (const Def& d : kDefs) {
    OdEntry& e = entries_[count_++];
    e.index = d.index;
    e.sub = d.sub;
    e.size = d.size;
    e.is_signed = d.is_signed;
    e.access = d.access;
    e.pdo_mappable = d.mappable;
    e.default_value = d.value + (d.plus_node ? node : 0u);
    e.name = d.name;
  }
  resetAll();
}

OdEntry* ObjectDictionary::find(std::uint16_t index, std::uint8_t sub) {
  for (std::size_t i = 0; i < count_; ++i)
    if (entries_[i].index == index && entries_[i].sub == sub) return &entries_[i];
  return nullptr;
}

const OdEntry* ObjectDictionary::find(std::uint16_t index, std::uint8_t sub) const {
  return const_cast<ObjectDictionary*>(this)->find(index, sub);
}

bool ObjectDictionary::hasIndex(std::uint16_t index) const {
  for (std::size_t i = 0; i < count_; ++i)
    if (entries_[i].index == index) return true;
  return false;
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

void ObjectDictionary::resetCommunication() {
  for (std::size_t i = 0; i < count_; ++i)
    if (entries_[i].index < 0x2000) entries_[i].value = entries_[i].default_value;
}

void ObjectDictionary::resetAll() {
  for (std::size_t i = 0; i < count_; ++i) entries_[i].value = entries_[i].default_value;
}

}  // namespace stewart::drive
