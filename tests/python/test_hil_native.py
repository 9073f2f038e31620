"""The native path, as a machine whose kernel has vcan takes it (a stock Ubuntu or Debian
kernel, a hosted CI runner): proven inside the guest, whose kernel has vcan, from a network
namespace without vcan0. `stewart-hil run` must not look for a VM there: it runs the rig in a
network namespace of its own (tools/vm/hil-env.sh makes vcan0 and LCM's multicast inside it),
as `./hil test` runs its HIL tier natively."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.hil


def test_run_takes_the_native_path_where_the_kernel_has_vcan(tmp_path):
    ns = f"stewart-native-{os.getpid()}"
    subprocess.run(["ip", "netns", "add", ns], check=True)
    out = tmp_path / "run"
    try:
        cmd = ["ip", "netns", "exec", ns, sys.executable, "-m", "stewart_hil.cli", "run"]
        cmd += ["--clock", "lockstep", "--duration", "0.3", "--out", str(out), "--no-plots"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    finally:
        subprocess.run(["ip", "netns", "del", ns], check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "running the rig natively in a network namespace of its own" in r.stdout, r.stdout
    assert "stewart-hil vm:" not in r.stdout, r.stdout  # no guest was booted
    ctl = json.loads((out / "logs" / "controller.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert ctl["state"] == "stopped" and not ctl["reaction"] and ctl["allocations_in_tick"] == 0
    assert summary["running_cycles"] >= 150 and summary["bus"]["frames"] > 0
