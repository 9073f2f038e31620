"""Faults injected on the wire by stewart-faultbridge between the controller (vcan0) and the
plant (vcan1) (docs/reliability.md): with no rule the rig through the bridge is the rig without
it, bit for bit in lockstep; a drive's TPDO1 lost for good is caught at exactly
supervisor.missing_tpdo_cycles; a single lost TPDO1 within that tolerance causes no reaction."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from conftest import project_binary
from hil_fixtures import rig_file
from test_hil_rig import RT, assert_equal_runs, controller, finish, plant, rows, sil, stop

pytestmark = pytest.mark.hil

PLANT_IFACE = "vcan1"


def plant_on_vcan1(processes, cfg: Path, *args: str):
    return plant(processes, cfg, *args, iface=PLANT_IFACE)


def bridge(processes, tmp: Path, rules: str | None):
    argv = [str(project_binary("stewart-faultbridge")), "--controller", "vcan0"]
    argv += ["--plant", PLANT_IFACE, "--ready-file", str(tmp / "bridge.ready")]
    if rules is not None:
        (tmp / "rules.toml").write_text(rules)
        argv += ["--rules", str(tmp / "rules.toml")]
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
    p = plant_on_vcan1(processes, cfg, "--mode", "lockstep")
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


def _rt_run(processes, tmp: Path, rules: str, duration_s: float = 3.0) -> tuple[dict, dict, list]:
    cfg = rig_file(tmp, **RT)
    b = bridge(processes, tmp, rules)
    p = plant_on_vcan1(processes, cfg)
    js = finish(
        processes,
        controller(processes, cfg, tmp, "--trajectory", "hold", "--duration", str(duration_s)),
        120,
    )
    stop(processes, p)
    bj = json.loads(stop(processes, b))
    return js, bj, rows(tmp / "controller.csv")


def test_a_tpdo1_lost_for_good_is_caught_at_missing_tpdo_cycles(processes, tmp_path):
    # Case 2 of docs/reliability.md: node 2's TPDO1 dropped from the bridge's SYNC 60 on (1.2 s
    # at 50 Hz, well into the hold). The cycle whose SYNC is the k-th the bridge forwarded misses
    # it first; the supervisor reacts when missing_tpdo_cycles cycles in a row have missed it:
    # at the (k + n - 1)-th cycle, n = RT's missing_tpdo_cycles (3).
    n = int(RT["missing_tpdo_cycles"])
    rules = (
        '[[rule]]\nname = "node 2 TPDO1 lost"\ndirection = "to_controller"\n'
        'cob_id = 0x182\nfrom_sync = 60\naction = "drop"\n'
    )
    js, bj, rs = _rt_run(processes, tmp_path, rules)
    assert bj["rules"][0]["applied"] >= 1
    # A guest freeze can make node 2's TPDO1 late in an earlier cycle too (isolated: no
    # reaction came of it); the rule's misses start at the bridge's SYNC 60.
    missing = [
        int(r["cycle"]) for r in rs if int(r["tpdo_missing"]) & 0x02 and int(r["cycle"]) >= 60
    ]
    assert missing, "the controller never saw node 2's TPDO1 missing"
    first = missing[0]
    reacting = [int(r["cycle"]) for r in rs if r["state"] == "reacting"]
    assert reacting, js
    assert reacting[0] == first + n - 1, (first, reacting[0])
    assert js["cause"] == "missing TPDO", js
    # The controller's cycle count and the bridge's SYNC count are the same clock: the first
    # miss is at the bridge's 60th SYNC, give or take the cycles before the bridge saw one.
    assert 60 <= first <= 60 + 2, first


def test_one_lost_tpdo1_within_the_tolerance_causes_no_reaction(processes, tmp_path):
    # Case 1: a single TPDO1 of node 4 lost (SYNC 60 only): missing for one cycle, fewer than
    # missing_tpdo_cycles: no reaction, the run ends with its requested stop.
    rules = (
        '[[rule]]\nname = "one TPDO1 of node 4"\ndirection = "to_controller"\n'
        'cob_id = 0x184\nfrom_sync = 60\nuntil_sync = 61\naction = "drop"\n'
    )
    js, bj, rs = _rt_run(processes, tmp_path, rules)
    assert bj["rules"][0]["applied"] == 1
    assert sum(1 for r in rs if int(r["tpdo_missing"]) & 0x08) >= 1
    assert js["state"] == "stopped" and js["cause"] == "", js
    assert not any(r["state"] == "reacting" for r in rs)


def test_a_killed_controller_ends_with_every_leg_on_its_brake(processes, tmp_path):
    # Case 6 (docs/reliability.md): the controller SIGKILLed while it holds the platform. The
    # drives' consumer of its heartbeat (0x1016:1 = RT's 2 s, three times the guest's longest
    # freeze of 0.64 s, docs/timing.md; SYNC and RPDO watchdogs off as in RT) runs out, 0x6007 = 3
    # quick stops each drive, which ramps its leg down, holds it while the brake closes, and
    # disables; the brakes then keep every leg where they closed. What the platform does before
    # the drives react is not bounded here: with the last forces and no law it diverges
    # (open-loop pole about 6 1/s, docs/reliability.md) and moves by centimetres in those 2 s.
    # (With 700 ms a guest freeze once timed a consumer out before the kill: 1 of 6 runs failed.)
    cfg = rig_file(tmp_path, **RT)
    p = plant(processes, cfg)
    ctl = controller(processes, cfg, tmp_path, "--trajectory", "hold")
    time.sleep(4.0)  # boot, enable, hold
    ctl.proc.kill()
    ctl.proc.wait()
    consumer_s = int(RT["drive_consumer_time_ms"]) / 1000.0
    brake_s = 0.02 + 0.02  # the brake's closing time and a period at 50 Hz (config/rig.toml)
    time.sleep(consumer_s + brake_s + 2.0)  # and 2 s of the guest's stalls
    pj = json.loads(stop(processes, p))
    assert {d["state"] for d in pj["drives"]} == {"switch on disabled"}, pj["drives"]
    assert all(d["heartbeat_timeouts"] == 1 for d in pj["drives"]), pj["drives"]
    # Every brake closed once. Whether one slips depends on the pose the drift left: its static
    # load can exceed the 1.5 kN holding force (22 slips in 1 of 4 runs), so it is not asserted.
    assert pj["brake_closings"] == 6, pj
    # Held: no leg moved from where its brake closed by more than a tenth of a count (the
    # constraint's stabilisation leaves only the integrator's round-off).
    assert pj["brake_hold_drift_max_m"] < 1e-8, pj["brake_hold_drift_max_m"]
