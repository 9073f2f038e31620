// Random and replay fuzz driver for the C++ CAN decoders (gcc, no libFuzzer needed): replays the
// corpus in can_protocol/fuzz/corpus, then mutates it and generates random frames for a bounded
// number of executions or a bounded time. Every input goes through decode() and each specific
// decoder; any decoded message must re-encode to the very same frame. Run under ASan+UBSan by the
// asan preset's ctest.
//   can_codec_fuzz --corpus DIR [--executions N] [--seconds S] [--min-executions N] [--seed N]
// Runs until N executions (seeded: the same inputs on every machine) or S seconds, whichever comes
// first; with only one of the two given only that one ends the run (neither: 5 s).
// Prints "executions: N"; exits 1 on a property failure or below the minimum execution count.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "run_budget.hpp"
#include "stewart/can/codec.hpp"

namespace {

using namespace stewart::can;

/// Corpus file layout: id u32 LE, flags u8 (1 rtr, 2 ext, 4 fd, 8 err, 16 brs), len u8, data.
bool readCorpusFile(const std::filesystem::path& p, Frame& f) {
  std::ifstream in(p, std::ios::binary);
  std::vector<unsigned char> b((std::istreambuf_iterator<char>(in)),
                               std::istreambuf_iterator<char>());
  if (b.size() < 6) return false;
  f = Frame{};
  f.id = static_cast<std::uint32_t>(b[0] | (b[1] << 8) | (b[2] << 16) |
                                    (static_cast<std::uint32_t>(b[3]) << 24));
  f.rtr = b[4] & 1;
  f.extended = b[4] & 2;
  f.fd = b[4] & 4;
  f.error = b[4] & 8;
  f.brs = b[4] & 16;
  f.len = static_cast<std::uint8_t>(
      std::min<std::size_t>(std::min<std::size_t>(b[5], kFdMaxLen), b.size() - 6));
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = b[6 + i];
  return true;
}

long g_failures = 0;

void check(const Frame& f) {
  const auto r = decode(f);
  // The specific decoders must never crash on any frame either.
  (void)decodeNmt(f), (void)decodeSync(f), (void)decodeEmcy(f), (void)decodeHeartbeat(f);
  (void)decodeTpdo1(f), (void)decodeRpdo1(f), (void)decodeTpdo2(f), (void)decodeSdo(f);
  if (!r) return;
  const Result<Frame> back =
      std::holds_alternative<Tpdo2>(*r) ? encode(std::get<Tpdo2>(*r), f.fd) : encode(*r);
  Frame expected = f;
  expected.brs = expected.fd;  // the rig's FD frames always switch bit rate; classic ones cannot
  if (!back || !(*back == expected)) {
    if (++g_failures <= 10) {
      std::fprintf(stderr, "property failed: id 0x%x len %u decoded but %s\n", f.id, f.len,
                   back ? "re-encoded differently" : toString(back.error()));
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string corpus;
  double seconds = -1;  // < 0: not given
  long long min_execs = 0, max_execs = -1;
  unsigned long long seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--corpus")
      corpus = argv[i + 1];
    else if (a == "--seconds")
      seconds = std::atof(argv[i + 1]);
    else if (a == "--min-executions")
      min_execs = std::atoll(argv[i + 1]);
    else if (a == "--executions")
      max_execs = std::atoll(argv[i + 1]);
    else if (a == "--seed")
      seed = std::strtoull(argv[i + 1], nullptr, 0);
    else {
      std::fprintf(stderr, "can_codec_fuzz: error: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  std::vector<Frame> seeds;
  if (!corpus.empty()) {
    if (!std::filesystem::is_directory(corpus)) {
      std::fprintf(stderr, "can_codec_fuzz: error: corpus %s is not a directory\n", corpus.c_str());
      return 2;
    }
    for (const auto& e : std::filesystem::directory_iterator(corpus)) {
      Frame f;
      if (readCorpusFile(e.path(), f)) seeds.push_back(f);
    }
  }
  long long execs = 0;
  for (const auto& f : seeds) {  // replay
    check(f);
    ++execs;
  }
  std::mt19937_64 rng(seed);
  const stewart::fuzz::RunBudget budget(max_execs, seconds, 5.0);
  while (budget.more(execs)) {
    for (int batch = 0; batch < 4096 && budget.belowCount(execs); ++batch, ++execs) {
      Frame f;
      const std::uint64_t r = rng();
      if (!seeds.empty() && (r & 3) != 0) {  // mutate a seed: 3 in 4
        f = seeds[(r >> 2) % seeds.size()];
        const int flips = 1 + static_cast<int>((r >> 20) % 4);
        for (int k = 0; k < flips; ++k) {
          const std::uint64_t m = rng();
          switch (m % 6) {
            case 0:
              f.data[(m >> 8) % kFdMaxLen] ^= static_cast<std::uint8_t>(1u << ((m >> 16) % 8));
              break;
            case 1: f.len = static_cast<std::uint8_t>((m >> 8) % (f.fd ? 65 : 9)); break;
            case 2: f.id ^= 1u << ((m >> 8) % 11); break;
            case 3: f.data[(m >> 8) % 8] = static_cast<std::uint8_t>(m >> 16); break;
            case 4: f.fd = !f.fd; break;
            default:
              f.rtr = ((m >> 8) & 7) == 0;
              f.extended = ((m >> 11) & 7) == 0;
              break;
          }
        }
      } else {  // a random frame
        f.id = static_cast<std::uint32_t>(r % 0x800);
        f.fd = ((r >> 12) & 15) == 0;
        f.len = static_cast<std::uint8_t>((r >> 16) % (f.fd ? 65 : 9));
        f.rtr = ((r >> 24) & 31) == 0;
        f.extended = ((r >> 29) & 31) == 0;
        f.error = ((r >> 34) & 63) == 0;
        for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(rng());
      }
      check(f);
    }
  }
  std::printf("executions: %lld (corpus %zu, %.1f s, seed %llu), property failures: %ld\n", execs,
              seeds.size(), budget.elapsedS(), seed, g_failures);
  if (g_failures > 0) return 1;
  if (execs < min_execs) {
    std::fprintf(stderr, "can_codec_fuzz: error: %lld executions, below the minimum %lld\n", execs,
                 min_execs);
    return 1;
  }
  return 0;
}
