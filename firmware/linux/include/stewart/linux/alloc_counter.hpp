// Counts heap allocations through operator new while armed: the controller arms it after
// start-up, and its run summary prints "allocations in tick: N", which must be 0. Link
// stewart::alloc_counter into the executable (it replaces the global operator new/delete).
#pragma once

#include <cstdint>

namespace stewart::linux_rt {

/// Starts counting (per process, all threads that allocate while armed count).
void armAllocationCounter();
void disarmAllocationCounter();
/// Allocations since the last arm.
std::uint64_t allocationsWhileArmed();
/// True if the replacement operator new is linked in (a counter that cannot count is refused).
bool allocationCounterLinked();

/// Counts only the calling thread's allocations while it is inside a scope (the tick).
class TickAllocationScope {
 public:
  TickAllocationScope();
  ~TickAllocationScope();
  TickAllocationScope(const TickAllocationScope&) = delete;
  TickAllocationScope& operator=(const TickAllocationScope&) = delete;
};
/// Allocations made inside TickAllocationScope on any thread since the last arm.
std::uint64_t allocationsInTicks();

}  // namespace stewart::linux_rt
