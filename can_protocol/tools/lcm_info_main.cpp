// stewart-lcm-info: the fingerprints of the rig's LCM types and one encoded sample of each as
// JSON, so that the Python side can check it decodes what the C++ side encodes.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "stewart/cli/cli.hpp"
#include "stewart_lcm/can_batch_t.hpp"
#include "stewart_lcm/can_frame_t.hpp"
#include "stewart_lcm/controller_status_t.hpp"
#include "stewart_lcm/plant_truth_t.hpp"

namespace {

template <class T>
std::string hexOf(const T& msg) {
  std::vector<unsigned char> buf(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(buf.data(), 0, static_cast<int>(buf.size()));
  std::string s;
  char b[3];
  for (unsigned char c : buf) {
    std::snprintf(b, sizeof b, "%02x", c);
    s += b;
  }
  return s;
}

stewart_lcm::can_frame_t sampleFrame() {
  stewart_lcm::can_frame_t f;
  f.utime = 1234567;
  f.seq = 42;
  f.kernel_timestamp_ns = 1765600000123456789;
  f.id = 0x183;
  f.flags = 0;
  f.len = 6;
  f.data = {0x27, 0x00, 0xfb, 0xff, 0xff, 0xff};
  return f;
}

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  CLI::App app{
      "The LCM types' hashes and a sample encoding of each, as JSON (checked against the "
      "Python encoding by test_lcm_types.py).",
      "stewart-lcm-info"};
  stewart::cli::conventions(app);
  stewart::cli::parse(app, argc, argv);
  const auto frame = sampleFrame();
  stewart_lcm::can_batch_t batch;
  batch.utime = 2000;
  batch.seq = 7;
  batch.kernel_drops = 3;
  batch.own_drops = 0;
  batch.frames = {frame, frame};
  batch.frames[1].seq = 43;
  batch.n = static_cast<int32_t>(batch.frames.size());
  stewart_lcm::controller_status_t status{};
  status.utime = 99;
  status.seq = 1;
  status.cycle = 500;
  status.force_cmd_n[2] = -1172.5;
  status.overruns = 2;
  status.statusword[1] = 0x0027;
  status.wakeup_latency_ns = 12345;
  status.force_per_mille[4] = -2345;
  stewart_lcm::plant_truth_t truth{};
  truth.t_s = 1.5;
  truth.sync_utime = 1499990;
  truth.pose_m_rad[2] = 0.395;
  truth.drive_state[5] = 4;
  const auto entry = [](unsigned long long hash, const std::string& sample) {
    char h[17];
    std::snprintf(h, sizeof h, "%016llx", hash);
    return nlohmann::ordered_json{{"hash", h}, {"sample", sample}};
  };
  const nlohmann::ordered_json j = {
      {"can_frame_t", entry(stewart_lcm::can_frame_t::getHash(), hexOf(frame))},
      {"can_batch_t", entry(stewart_lcm::can_batch_t::getHash(), hexOf(batch))},
      {"controller_status_t", entry(stewart_lcm::controller_status_t::getHash(), hexOf(status))},
      {"plant_truth_t", entry(stewart_lcm::plant_truth_t::getHash(), hexOf(truth))},
  };
  std::cout << j.dump() << '\n';
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<>("stewart-lcm-info", [&] { return mainBody(argc, argv); });
}
