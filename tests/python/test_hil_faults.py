"""stewart-faultbridge between the controller (vcan0) and the plant (vcan1) (docs/fault-bridge.md):
with no rule the rig through the bridge is the rig without it, bit for bit in lockstep. The
catalog's cases with rules are test_hil_catalog.py."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from conftest import project_binary
from hil_fixtures import rig_file
from test_hil_rig import assert_equal_runs, controller, finish, plant, rows, sil, stop

pytestmark = pytest.mark.hil

PLANT_IFACE = "vcan1"


def plant_on_vcan1(processes, cfg: Path, *args: str):
    return plant(processes, cfg, *args, iface=PLANT_IFACE)


def bridge(processes, tmp: Path, rules: str | None):
    argv = [str(project_binary("stewart-faultbridge")), "--controller-can", "vcan0"]
    argv += ["--plant-can", PLANT_IFACE, "--ready-file", str(tmp / "bridge.ready")]
    if rules is not None:
        (tmp / "rules.toml").write_text(rules)
        argv += ["--faults", str(tmp / "rules.toml")]
    b = processes.start("bridge", argv)
    deadline = time.monotonic() + 20
    while not (tmp / "bridge.ready").exists():
        assert b.proc.poll() is None, f"stewart-faultbridge exited: {b.stderr()}"
        assert time.monotonic() < deadline, "stewart-faultbridge did not start"
        time.sleep(0.05)
    return b


def test_through_the_bridge_without_rules_the_lockstep_rig_equals_the_sil(processes, tmp_path):
    # Lockstep: the controller waits for each cycle's TPDOs, so forwarding latency changes no
    # number; the bound is equality (assert_equal_runs: 1e-9, the CSV's printing).
    cfg = rig_file(tmp_path)
    b = bridge(processes, tmp_path, None)
    p = plant_on_vcan1(processes, cfg, "--clock", "lockstep")
    argv = ["--clock", "lockstep", "--trajectory", "circle", "--duration", "1.0"]
    js = finish(processes, controller(processes, cfg, tmp_path, *argv), 300)
    pj = json.loads(stop(processes, p))
    bj = json.loads(stop(processes, b))
    sil(cfg, tmp_path / "sil.csv", "--trajectory", "circle", "--duration", "1.0")
    assert_equal_runs(rows(tmp_path / "controller.csv"), rows(tmp_path / "sil.csv"))
    assert js["state"] == "stopped" and js["kernel_drops"] == pj["kernel_drops"] == 0
    # Every frame crossed: what the controller sent is what the plant received, and back.
    assert bj["to_plant"]["forwarded"] == bj["to_plant"]["received"] == pj["received"]
    assert bj["to_controller"]["forwarded"] == bj["to_controller"]["received"]
    assert bj["send_failures"] == bj["kernel_drops"] == 0
    assert bj["syncs"] == pj["syncs"] == js["cycles"]
    assert bj["latency_us"]["n"] > 0
