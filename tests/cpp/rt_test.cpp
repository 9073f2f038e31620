// The controller's Linux helpers: the telemetry ring keeps order across wrap-around and counts
// what a full ring drops, also between two threads; the allocation counter counts an allocation
// inside a tick scope, and only there and only while armed; the real-time set-up reports what it
// got, with a notice for each refusal and memory locking checked in VmLck.
#include <gtest/gtest.h>
#include <sched.h>

#include <thread>
#include <vector>

#include "stewart/linux/alloc_counter.hpp"
#include "stewart/linux/realtime.hpp"
#include "stewart/linux/spsc_ring.hpp"

namespace stewart::linux_rt {
namespace {

TEST(SpscRing, OrderAcrossWrapAndCountedDrops) {
  SpscRing<int, 8> r;
  int v = 0;
  for (int round = 0; round < 5; ++round) {
    for (int i = 0; i < 6; ++i) ASSERT_TRUE(r.push(round * 10 + i));
    for (int i = 0; i < 6; ++i) {
      ASSERT_TRUE(r.pop(v));
      EXPECT_EQ(v, round * 10 + i);
    }
  }
  EXPECT_FALSE(r.pop(v));
  for (int i = 0; i < 8; ++i) ASSERT_TRUE(r.push(i));
  EXPECT_FALSE(r.push(99)) << "full: the new element is dropped";
  EXPECT_EQ(r.dropped(), 1u);
  ASSERT_TRUE(r.pop(v));
  EXPECT_EQ(v, 0) << "the oldest survives";
}

TEST(SpscRing, TwoThreadsSeeEveryPushedElementInOrder) {
  SpscRing<std::uint64_t, 1024> r;
  constexpr std::uint64_t kN = 200'000;
  std::vector<std::uint64_t> got;
  got.reserve(kN);
  std::thread consumer([&] {
    std::uint64_t v = 0;
    while (got.size() + r.dropped() < kN)
      if (r.pop(v)) got.push_back(v);
  });
  for (std::uint64_t i = 0; i < kN; ++i) r.push(i);
  consumer.join();
  for (std::size_t k = 1; k < got.size(); ++k) ASSERT_LT(got[k - 1], got[k]);
  EXPECT_EQ(got.size() + r.dropped(), kN);
}

TEST(AllocationCounter, CountsInsideTheTickScopeOnlyWhileArmed) {
  ASSERT_TRUE(allocationCounterLinked());
  std::vector<int> reserved;
  reserved.reserve(64);
  armAllocationCounter();
  {
    TickAllocationScope tick;
    for (int i = 0; i < 64; ++i) reserved.push_back(i);  // within capacity: no allocation
  }
  EXPECT_EQ(allocationsInTicks(), 0u);
  {
    TickAllocationScope tick;
    // A direct call: a new-expression whose result is unused may be elided by the compiler.
    void* p = ::operator new(16);
    ::operator delete(p);
  }
  EXPECT_EQ(allocationsInTicks(), 1u);
  void* outside = ::operator new(16);
  ::operator delete(outside);
  EXPECT_EQ(allocationsInTicks(), 1u) << "outside a tick: counted in all, not in ticks";
  EXPECT_GE(allocationsWhileArmed(), 2u);
  disarmAllocationCounter();
  {
    TickAllocationScope tick;
    void* again = ::operator new(16);
    ::operator delete(again);
  }
  EXPECT_EQ(allocationsInTicks(), 1u) << "disarmed";
}

TEST(Realtime, ReportsWhatItGotWithANoticeForEachRefusal) {
  RealtimeOptions o;
  o.fifo_priority = 1;  // the lowest real-time priority: enough to see the permission
  const RealtimeReport r = setupRealtime(o);
  bool fifo_notice = false, lock_notice = false;
  for (const auto& n : r.notices) {
    fifo_notice = fifo_notice || n.find("SCHED_FIFO") != std::string::npos;
    lock_notice = lock_notice || n.find("lock") != std::string::npos;
  }
  EXPECT_EQ(r.fifo, !fifo_notice);
  EXPECT_EQ(r.memory_locked, r.vm_lock_kb > 0);
  EXPECT_EQ(r.memory_locked, !lock_notice) << "an unlocked process says so";
  if (r.fifo) {
    EXPECT_EQ(sched_getscheduler(0), SCHED_FIFO);
    sched_param sp{};
    sched_setscheduler(0, SCHED_OTHER, &sp);
  }
  for (const auto& n : r.notices) std::printf("notice: %s\n", n.c_str());
}

}  // namespace
}  // namespace stewart::linux_rt

#include <ctime>

#include "stewart/linux/clocks.hpp"

namespace stewart::linux_rt {
namespace {

void sleepNs(std::int64_t ns) {
  timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  nanosleep(&ts, nullptr);
}

TEST(WallClock, StaysOnTheGridCountsOverrunsAndNeverBursts) {
  constexpr std::int64_t T = 2'000'000;  // 2 ms
  const std::int64_t t0 = monotonicNs() + T;
  WallClock clock(T, t0);
  std::vector<control::CycleTiming> cycles;
  for (int k = 0; k < 100; ++k) {
    cycles.push_back(clock.next());
    if (k == 40) sleepNs(5 * T + T / 4);  // an overrun of five periods and a quarter
  }
  std::uint64_t skipped = 0;
  for (std::size_t k = 0; k < cycles.size(); ++k) {
    const auto& c = cycles[k];
    EXPECT_EQ((c.deadline_ns - t0) % T, 0) << "deadline on the grid t0 + k T";
    EXPECT_GE(c.start_ns, c.deadline_ns) << "never early";
    skipped += c.skipped;
    if (k > 0) {
      // By construction: the next deadline is at least T/2 after the start of the last cycle.
      EXPECT_GE(c.start_ns - cycles[k - 1].start_ns, T / 2) << "a catch-up burst at " << k;
      EXPECT_EQ(c.deadline_ns - cycles[k - 1].deadline_ns, T * (1 + c.skipped)) << k;
    }
  }
  // At least the five whole periods slept through are skipped (more if this shared machine was
  // slow elsewhere too), and counted where they happened.
  EXPECT_GE(cycles[41].skipped, 5u);
  EXPECT_EQ(clock.overruns(), skipped);
}

TEST(WallClock, SkipsOnlyWhenTheLastCycleOverranOrWokeTooLate) {
  // Cycles that work 0.6 T: longer than T/2, shorter than T. A skip is due exactly when the last
  // cycle ended after the next grid point, or started less than T/2 before it; never otherwise
  // (the policy before this test skipped whenever a cycle worked longer than T/2).
  constexpr std::int64_t T = 10'000'000;  // 10 ms
  WallClock clock(T, monotonicNs() + T);
  std::vector<control::CycleTiming> cycles;
  std::vector<std::int64_t> ends;
  for (int k = 0; k < 60; ++k) {
    cycles.push_back(clock.next());
    sleepNs(6 * T / 10);
    ends.push_back(monotonicNs());
  }
  for (std::size_t k = 1; k < cycles.size(); ++k) {
    const std::int64_t due = cycles[k - 1].deadline_ns + T;
    const bool must = ends[k - 1] > due || cycles[k - 1].start_ns + T / 2 > due;
    EXPECT_EQ(cycles[k].skipped > 0, must) << "cycle " << k;
  }
}

TEST(LockstepClock, StartsAtOnce) {
  LockstepClock c;
  const auto t = c.next();
  EXPECT_EQ(t.lateness_ns, 0);
  EXPECT_TRUE(c.lockstep());
}

}  // namespace
}  // namespace stewart::linux_rt
