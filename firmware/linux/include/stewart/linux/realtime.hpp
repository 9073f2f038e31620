// Real-time set-up of a Linux process (mlockall, SCHED_FIFO, CPU affinity) that reports what it
// got instead of failing: every refusal becomes a notice with the reason, and memory locking is
// verified in /proc/self/status (VmLck), since under ASan mlockall succeeds without locking.
#pragma once

#include <string>
#include <vector>

namespace stewart::linux_rt {

struct RealtimeOptions {
  bool lock_memory = true;
  int fifo_priority = 80;  ///< SCHED_FIFO priority; 0 = stay SCHED_OTHER
  int cpu = -1;            ///< pin to this CPU; -1 = no affinity
};

struct RealtimeReport {
  bool memory_locked = false;  ///< VmLck > 0 after mlockall
  long vm_lock_kb = 0;
  bool fifo = false;
  int priority = 0;
  bool pinned = false;
  std::vector<std::string> notices;  ///< one line per refusal, with the reason
};

RealtimeReport setupRealtime(const RealtimeOptions& options);
/// VmLck of this process [kB] from /proc/self/status; -1 if unreadable.
long vmLockKb();

}  // namespace stewart::linux_rt
