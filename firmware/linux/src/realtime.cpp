#include "stewart/linux/realtime.hpp"

#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace stewart::linux_rt {

long vmLockKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmLck:", 0) == 0) {
      std::istringstream is(line.substr(6));
      long kb = -1;
      is >> kb;
      return kb;
    }
  }
  return -1;
}

RealtimeReport setupRealtime(const RealtimeOptions& o) {
  RealtimeReport r;
  if (o.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
      r.notices.push_back(std::string("mlockall failed (") + std::strerror(errno) +
                          "): pages may be swapped or faulted in during the loop");
    }
    r.vm_lock_kb = vmLockKb();
    r.memory_locked = r.vm_lock_kb > 0;
    if (!r.memory_locked && r.notices.empty()) {
      r.notices.push_back("mlockall reported success but VmLck is " + std::to_string(r.vm_lock_kb) +
                          " kB (e.g. under AddressSanitizer): memory is not locked");
    }
  }
  if (o.fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = o.fifo_priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0) {
      r.fifo = true;
      r.priority = o.fifo_priority;
    } else {
      r.notices.push_back("SCHED_FIFO " + std::to_string(o.fifo_priority) + " refused (" +
                          std::strerror(errno) +
                          "): running SCHED_OTHER, wake-ups may be late under load");
    }
  }
  if (o.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(o.cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) == 0)
      r.pinned = true;
    else
      r.notices.push_back("pinning to CPU " + std::to_string(o.cpu) + " refused (" +
                          std::strerror(errno) + ")");
  }
  return r;
}

}  // namespace stewart::linux_rt
