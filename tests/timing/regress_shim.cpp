// Test-only LD_PRELOAD shim that makes stewart-controller's loop worse in one of four known ways,
// so that the timing tests' power can be measured (docs/timing.md "What the checks catch").
// Nothing of it is in the shipped controller: it interposes libc calls the loop already makes.
//
// STEWART_REGRESS selects the regression:
//   sched-other  sched_setscheduler(SCHED_FIFO) "succeeds" without changing anything: the
//                controller believes and reports SCHED_FIFO but runs SCHED_OTHER.
//   sleep        every 10th wake-up of the pacer (the main thread's absolute clock_nanosleep)
//                sleeps 1 ms more before the cycle starts.
//   compute      the main thread's CPU time from each wake-up to the next pacer call is spun
//                once more by half (+50 % of the cycle's compute, at the cycle's end).
//   mutex        the main thread takes a mutex at each wake-up; the telemetry thread (another
//                thread's relative sleep: its 2 ms idle poll) holds that mutex for 2 ms at every
//                10th of its sleeps, at a phase the tick does not choose.
// An unknown name is refused on stderr and the process exits 2 (a regression that silently did
// nothing would read as one the checks missed).
#include <dlfcn.h>
#include <pthread.h>
#include <sched.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>

namespace {

enum class Kind { kNone, kSchedOther, kSleep, kCompute, kMutex };

constexpr long kSleepNs = 1'000'000;    // the injected sleep [ns]
constexpr int kSleepEvery = 10;         // every 10th tick
constexpr double kComputeFactor = 0.5;  // +50 % of the cycle's CPU time
constexpr long kHoldNs = 2'000'000;     // the telemetry thread's hold [ns]
constexpr int kHoldEvery = 10;          // at every 10th of its idle sleeps

Kind g_kind = Kind::kNone;
pthread_mutex_t g_mutex = PTHREAD_MUTEX_INITIALIZER;
std::atomic<std::uint64_t> g_injected{0};  // how many times the regression acted
std::atomic<std::uint64_t> g_blocked{0};   // mutex: wake-ups that found it held
int g_ticks = 0;                           // the pacer's wake-ups (main thread only)
std::int64_t g_cpu_at_wake_ns = -1;        // the main thread's CPU time at the last wake-up
thread_local int t_sleeps = 0;             // a non-main thread's relative sleeps

using ClockNanosleep = int (*)(clockid_t, int, const timespec*, timespec*);
using Nanosleep = int (*)(const timespec*, timespec*);
using SchedSetscheduler = int (*)(pid_t, int, const sched_param*);

template <class F>
F next(const char* name) {
  void* p = dlsym(RTLD_NEXT, name);
  if (p == nullptr) {
    std::fprintf(stderr, "stewart-regress: %s not found in libc: %s\n", name, dlerror());
    std::_Exit(2);
  }
  return reinterpret_cast<F>(p);
}

bool mainThread() {
  return static_cast<pid_t>(syscall(SYS_gettid)) == getpid();
}

std::int64_t threadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// A relative sleep through the real clock_nanosleep (never through this shim again).
void realSleep(long ns) {
  static const auto real = next<ClockNanosleep>("clock_nanosleep");
  timespec ts{0, ns};
  while (real(CLOCK_MONOTONIC, 0, &ts, &ts) == EINTR) {
  }
}

void spinCpu(std::int64_t ns) {
  const std::int64_t until = threadCpuNs() + ns;
  while (threadCpuNs() < until) {
  }
}

// A relative sleep of a thread other than the main one: the telemetry thread's idle poll.
void onOtherThreadSleep() {
  if (g_kind != Kind::kMutex || ++t_sleeps % kHoldEvery != 0) return;
  pthread_mutex_lock(&g_mutex);
  realSleep(kHoldNs);
  pthread_mutex_unlock(&g_mutex);
  g_injected.fetch_add(1, std::memory_order_relaxed);
}

__attribute__((constructor)) void init() {
  const char* v = std::getenv("STEWART_REGRESS");
  if (v == nullptr || *v == '\0') return;
  if (std::strcmp(v, "sched-other") == 0)
    g_kind = Kind::kSchedOther;
  else if (std::strcmp(v, "sleep") == 0)
    g_kind = Kind::kSleep;
  else if (std::strcmp(v, "compute") == 0)
    g_kind = Kind::kCompute;
  else if (std::strcmp(v, "mutex") == 0)
    g_kind = Kind::kMutex;
  else {
    std::fprintf(stderr,
                 "stewart-regress: STEWART_REGRESS=%s is none of sched-other, sleep, compute, "
                 "mutex\n",
                 v);
    std::_Exit(2);
  }
}

// What it did, for the run's log: a regression that never acted did not test anything.
__attribute__((destructor)) void report() {
  if (g_kind == Kind::kNone || (g_ticks == 0 && g_injected.load() == 0)) return;
  std::fprintf(stderr,
               "stewart-regress: %s acted %llu times over %d pacer wake-ups (%llu of them found "
               "the mutex held)\n",
               std::getenv("STEWART_REGRESS"), static_cast<unsigned long long>(g_injected.load()),
               g_ticks, static_cast<unsigned long long>(g_blocked.load()));
}

}  // namespace

extern "C" {

int sched_setscheduler(pid_t pid, int policy, const sched_param* param) {
  static const auto real = next<SchedSetscheduler>("sched_setscheduler");
  if (g_kind == Kind::kSchedOther && policy == SCHED_FIFO) {
    g_injected.fetch_add(1, std::memory_order_relaxed);
    return 0;
  }
  return real(pid, policy, param);
}

int clock_nanosleep(clockid_t clock, int flags, const timespec* request, timespec* remain) {
  static const auto real = next<ClockNanosleep>("clock_nanosleep");
  const bool pacer = (flags & TIMER_ABSTIME) != 0 && mainThread();
  if (!pacer) {
    if (!mainThread()) onOtherThreadSleep();
    return real(clock, flags, request, remain);
  }
  if (g_kind == Kind::kCompute && g_cpu_at_wake_ns >= 0) {
    const auto spent = static_cast<double>(threadCpuNs() - g_cpu_at_wake_ns);
    spinCpu(static_cast<std::int64_t>(kComputeFactor * spent));
    g_injected.fetch_add(1, std::memory_order_relaxed);
  }
  const int rc = real(clock, flags, request, remain);
  ++g_ticks;
  if (g_kind == Kind::kSleep && g_ticks % kSleepEvery == 0) {
    realSleep(kSleepNs);
    g_injected.fetch_add(1, std::memory_order_relaxed);
  }
  if (g_kind == Kind::kMutex) {
    if (pthread_mutex_trylock(&g_mutex) != 0) {
      g_blocked.fetch_add(1, std::memory_order_relaxed);
      pthread_mutex_lock(&g_mutex);
    }
    pthread_mutex_unlock(&g_mutex);
  }
  if (g_kind == Kind::kCompute) g_cpu_at_wake_ns = threadCpuNs();
  return rc;
}

// std::this_thread::sleep_for reaches the kernel through nanosleep, not clock_nanosleep.
int nanosleep(const timespec* request, timespec* remain) {
  static const auto real = next<Nanosleep>("nanosleep");
  if (!mainThread()) onOtherThreadSleep();
  return real(request, remain);
}

}  // extern "C"
