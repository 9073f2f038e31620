"""The timing tests' injected regressions (tests/timing/regress_shim.cpp), native: each does what
docs/timing.md says to a process that makes the calls the controller's loop makes, and says how
often it acted; an unknown name is refused. Python stands in for the loop: on Linux its
time.sleep is an absolute clock_nanosleep on the main thread (the pacer's call) and its
os.sched_setscheduler goes through libc."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from stewart_hil.experiments import procview
from stewart_hil.paths import PRESET_DIRS, ROOT, bin_dir


def _shim() -> Path:
    """The build under test's shim; a sanitizer build has none (AddressSanitizer must be the
    first library loaded), so there the default build's, which the suite builds first."""
    cache = bin_dir().parent / "CMakeCache.txt"
    if cache.is_file() and "STEWART_SANITIZE:BOOL=ON" in cache.read_text():
        shim = ROOT / PRESET_DIRS["default"] / "bin" / "libstewart-regress.so"
        assert shim.is_file(), f"{shim}: not built (the default build has the shim)"
        return shim
    return procview.regress_shim()  # a RigError naming the path if the build lacks it


def _run(kind: str, code: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, LD_PRELOAD=str(_shim()), STEWART_REGRESS=kind)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )


def test_sched_other_reports_success_and_leaves_the_policy_alone():
    code = (
        "import os\n"
        "os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))\n"
        "print(os.sched_getscheduler(0))\n"
    )
    r = _run("sched-other", code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(os.SCHED_OTHER)  # the call "succeeded", nothing changed
    assert "sched-other acted 1 times" in r.stderr, r.stderr


def test_sleep_adds_a_millisecond_to_every_tenth_wake_up():
    # 30 pacer wake-ups of 1 ms: the 10th, 20th and 30th sleep 1 ms more (3 ms in all).
    code = (
        "import time\n"
        "d = []\n"
        "for _ in range(30):\n"
        "    t = time.monotonic(); time.sleep(0.001); d.append(time.monotonic() - t)\n"
        "print(d)\n"
    )
    r = _run("sleep", code)
    assert r.returncode == 0, r.stderr
    assert "sleep acted 3 times over 30 pacer wake-ups" in r.stderr, r.stderr
    # A sleep never returns early, so the slept wake-ups took at least 1 + 1 ms whatever the
    # machine's load (no upper bound is asserted: a loaded machine makes any of them longer).
    d = eval(r.stdout)
    assert all(d[k] >= 0.002 for k in (9, 19, 29)), d


def test_compute_spins_half_the_cycles_cpu_time_again():
    # 10 cycles of 20 ms of CPU each: 9 of them (after the first wake-up) spun 10 ms more.
    code = (
        "import time\n"
        "time.sleep(0.001)\n"
        "t0 = time.thread_time()\n"
        "for _ in range(10):\n"
        "    t = time.thread_time()\n"
        "    while time.thread_time() - t < 0.02: pass\n"
        "    time.sleep(0.001)\n"
        "print(time.thread_time() - t0)\n"
    )
    r = _run("compute", code)
    assert r.returncode == 0, r.stderr
    assert float(r.stdout) >= 10 * 0.02 * 1.5 * 0.95, r.stdout
    assert "compute acted 10 times" in r.stderr, r.stderr


def test_mutex_makes_the_loop_wait_for_another_threads_hold():
    # A second thread polls every 0.5 ms and holds the lock 2 ms at every 10th poll; the main
    # thread's 1 ms wake-ups (400 of them, outlasting the 30 holds) find it held some of the time.
    code = (
        "import threading, time\n"
        "def bg():\n"
        "    for _ in range(300): time.sleep(0.0005)\n"
        "th = threading.Thread(target=bg); th.start()\n"
        "for _ in range(400): time.sleep(0.001)\n"
        "th.join()\n"
    )
    r = _run("mutex", code)
    assert r.returncode == 0, r.stderr
    line = next(x for x in r.stderr.splitlines() if "mutex acted" in x)
    held = int(line.split("(")[1].split()[0])
    assert "acted 30 times" in line and held > 0, line


def test_an_unknown_regression_is_refused():
    r = _run("slower", "print('ran')")
    assert r.returncode == 2 and "ran" not in r.stdout
    assert "STEWART_REGRESS=slower is none of sched-other, sleep, compute, mutex" in r.stderr
