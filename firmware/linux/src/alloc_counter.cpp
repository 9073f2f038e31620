// Replacement of the global operator new/delete that counts, when armed, the allocations made
// inside a tick scope. Only counters, no locks: safe from any thread.
#include "stewart/linux/alloc_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

namespace stewart::linux_rt {
namespace {

std::atomic<bool> g_armed{false};
std::atomic<std::uint64_t> g_all{0};
std::atomic<std::uint64_t> g_in_ticks{0};
thread_local int t_in_tick = 0;

void count() {
  if (!g_armed.load(std::memory_order_relaxed)) return;
  g_all.fetch_add(1, std::memory_order_relaxed);
  if (t_in_tick > 0) g_in_ticks.fetch_add(1, std::memory_order_relaxed);
}

void* allocate(std::size_t n) {
  count();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}

void* allocateAligned(std::size_t n, std::align_val_t al) {
  count();
  const auto a = static_cast<std::size_t>(al);
  const std::size_t size = (n + a - 1) / a * a;
  if (void* p = std::aligned_alloc(a, size ? size : a)) return p;
  throw std::bad_alloc();
}

}  // namespace

void armAllocationCounter() {
  g_all.store(0);
  g_in_ticks.store(0);
  g_armed.store(true);
}
void disarmAllocationCounter() {
  g_armed.store(false);
}
std::uint64_t allocationsWhileArmed() {
  return g_all.load();
}
std::uint64_t allocationsInTicks() {
  return g_in_ticks.load();
}
bool allocationCounterLinked() {
  return true;
}

TickAllocationScope::TickAllocationScope() {
  ++t_in_tick;
}
TickAllocationScope::~TickAllocationScope() {
  --t_in_tick;
}

}  // namespace stewart::linux_rt

void* operator new(std::size_t n) {
  return stewart::linux_rt::allocate(n);
}
void* operator new[](std::size_t n) {
  return stewart::linux_rt::allocate(n);
}
void* operator new(std::size_t n, std::align_val_t a) {
  return stewart::linux_rt::allocateAligned(n, a);
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return stewart::linux_rt::allocateAligned(n, a);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
