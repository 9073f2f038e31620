// A consumer of the installed stewart_hil: the home leg lengths from the shipped parameter
// file, and one RPDO1 encoded by the wire contract's codec (checked by test_install.py against
// `stewart-model ik` and can_protocol/vectors).
#include <cstdio>
#include <string>

#include "stewart/can/codec.hpp"
#include "stewart/can/memory_bus.hpp"
#include "stewart/config/config.hpp"
#include "stewart/model/model.hpp"

int main() {
  using namespace stewart;
  const auto loaded = config::loadParameters(std::string(STEWART_DATA_DIR) + "/config/paper.toml");
  const model::Model m(loaded.params);
  model::KinematicsData kin;
  model::inverseKinematics(m, loaded.params.home, kin);
  std::printf("L");
  for (int i = 0; i < 6; ++i) std::printf(" %.17g", kin.L(i));
  const auto f = can::encode(can::Rpdo1{3, 0x000F, -250});
  if (!f) return 1;
  // Through the in-memory transport, from one endpoint to another.
  can::MemoryBus bus;
  can::MemoryEndpoint& a = bus.attach();
  can::MemoryEndpoint& b = bus.attach();
  can::Frame got;
  if (a.send(*f) != can::SendStatus::kOk) return 2;
  if (b.receive(got, std::chrono::nanoseconds::zero()) != can::ReceiveStatus::kFrame) return 3;
  std::printf("\nrpdo1 %03X", static_cast<unsigned>(got.id));
  for (int i = 0; i < got.len; ++i) std::printf(" %02X", got.data[static_cast<std::size_t>(i)]);
  std::printf("\n");
  return 0;
}
