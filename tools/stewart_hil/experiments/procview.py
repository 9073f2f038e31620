"""What the kernel says of a measured process, and the test-only regression shim a timing point
can preload into it (docs/timing.md): CPU time, each thread's scheduling, the shim's path."""

from __future__ import annotations

import os
from pathlib import Path

from stewart_hil.paths import bin_dir
from stewart_hil.rig.processes import RigError


def cpu_s(pid: int) -> float:
    """User + system CPU time of process `pid` so far, all threads [s] (/proc/PID/stat)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def regress_shim() -> Path:
    """The test-only regression shim (tests/timing/regress_shim.cpp), beside the executables."""
    shim = bin_dir() / "libstewart-regress.so"
    if not shim.is_file():
        raise RigError(
            f"{shim} not found: --inject needs the default build's tests/timing "
            "(not built with the sanitizers)"
        )
    return shim


_POLICIES = {0: "OTHER", 1: "FIFO", 2: "RR", 3: "BATCH", 5: "IDLE", 6: "DEADLINE"}


def thread_sched(pid: int) -> list[str]:
    """Each thread's scheduling as the kernel has it, main thread first: "FIFO 80", "OTHER"
    (/proc/PID/task/TID/stat fields 40 rt_priority and 41 policy, counted after the comm's
    closing parenthesis); [] once the process is gone."""
    out = []
    try:
        tids = sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return []
    for tid in tids:
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # fields 3.. of proc(5)
        prio, policy = int(fields[40 - 3]), int(fields[41 - 3])
        name = _POLICIES.get(policy, str(policy))
        out.append(f"{name} {prio}" if policy in (1, 2) else name)
    return out
