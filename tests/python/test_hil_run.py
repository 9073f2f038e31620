"""`stewart-hil run` end to end on vcan: plant, controller, bridge and logger start and stop; the
run leaves its log, CSV, summary and plots, and the printed summary is what `stewart-hil report`
computes from that log. The first test runs the console script as a process, as a user does; the
second calls its main() in this process (hil_fixtures.stewart_hil_cli)."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import tomllib

import pytest
from stewart_hil.logs import report
from stewart_hil.provenance import version
from stewart_hil.rig import guest

pytestmark = pytest.mark.hil


def ctl_config_value(path, key: str) -> float:
    """A [controller] value of a rig file."""
    return tomllib.loads(path.read_text())["controller"][key]


def test_run_prints_what_report_computes_from_its_log(tmp_path, lcm_url):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "stewart_hil.cli", "run", "--clock", "lockstep"]
    cmd += ["--duration", "0.5", "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ("rig.lcmlog", "controller.csv", "summary.md", "summary.json", "tracking.png"):
        assert (out / name).stat().st_size > 0, name
    printed = json.loads((out / "summary.json").read_text())
    again = report.summarize(report.read_log(out / "rig.lcmlog"))
    assert again == {k: v for k, v in printed.items() if k not in report.RUN_KEYS}
    assert report.summary_text(again) in r.stdout
    # The verdict first, over the log and the processes; where the run came from; the files by
    # their names in the run folder, the processes' own output in logs/, nothing left over.
    assert printed["verdict"] == "ok" and r.stdout.count("verdict: ok (") == 1, r.stdout
    assert printed["provenance"]["command"].startswith("stewart-hil run --clock lockstep")
    commit = printed["provenance"]["commit"]  # None where git cannot read the checkout
    assert printed["provenance"]["version"] == version()
    assert commit is None or re.fullmatch(r"[0-9a-f]{12}(-dirty)?", commit), commit
    assert printed["files"]["log"] == "rig.lcmlog" and printed["files"]["processes"] == "logs"
    assert set(printed["processes"]) == {"controller", "plant", "can2lcm"}, printed["processes"]
    assert not list(out.rglob("*.ready")) and all(f.stat().st_size for f in out.rglob("*.log"))
    # (The command is the user's, as typed: its --out may name this folder.)
    paths = {k: v for k, v in printed.items() if k != "provenance"}
    assert str(out) not in (out / "summary.md").read_text() + json.dumps(paths)
    # Lockstep: the SYNC intervals are the loop's pace, never given as jitter.
    assert "sync_jitter_std_us" not in printed["bus"] and "sync_period_std_ms" not in printed
    assert "jitter std" not in report.summary_text(printed)
    assert "not a clock's jitter" in r.stdout
    # Every cycle's telemetry reached the log (the logger is subscribed before the rig starts
    # and stopped by its own SIGINT handler, which writes what it holds), as did every frame.
    ctl = json.loads((out / "logs" / "controller.json").read_text())
    assert f"telemetry in the log: {ctl['cycles']} of {ctl['lcm_published']}" in r.stdout
    assert ctl["lcm_published"] == ctl["cycles"] == again["cycles"]
    # And one plant truth per SYNC the plant read, also where it read two in one pass of its
    # loop (each has its own sample).
    plant = json.loads((out / "logs" / "plant.json").read_text())
    assert plant["lcm_published"] == plant["syncs"] > 0, plant
    bridged = json.loads((out / "logs" / "can2lcm.json").read_text())
    assert again["bus"]["frames"] == bridged["frames"] > 0 and bridged["kernel_drops"] == 0
    assert "allocations in tick: 0" in r.stdout and ctl["state"] == "stopped"
    # 0.5 s at 500 Hz: 250 running cycles in the CSV, each with its reference and measurement.
    with (out / "controller.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert sum(r["state"] == "running" for r in rows) >= 250 and not ctl["reaction"]
    # Progress: the controller's --progress lines (one per second of wall time, in its log)
    # became the run's "rig: ..." lines; a pipe gets the first at once, then one per 10 s.
    lines = [
        ln for ln in (out / "logs" / "controller.log").read_text().splitlines() if "progress:" in ln
    ]
    shown = [ln for ln in r.stdout.splitlines() if ln.startswith("rig: ")]
    assert lines and shown, r.stdout
    assert re.match(r"rig: +\d+ % \(t [0-9.]+ of 0.5 s\), cycle \d+, ", shown[0]), shown[0]
    # The lockstep run says so instead of showing wake-up latencies of zero.
    assert printed["clock"] == "lockstep" and "lockstep: no wake-up latency" in r.stdout
    # In the TCG guest its wall-time watchdogs outlast the guest's freezes (guest.GUEST_LOCKSTEP).
    if guest.in_guest():
        assert "lockstep in the TCG guest: config/rig.toml with" in r.stdout, r.stdout
        assert ctl_config_value(out / "guest-lockstep" / "rig.toml", "sdo_timeout_s") == 2.0


def test_run_with_faults_puts_the_bridge_between_and_logs_each_injection(
    tmp_path, lcm_url, stewart_hil_cli
):
    # stewart-hil run --faults: the plant on vcan1, stewart-faultbridge between it and the
    # controller on vcan0. A rule that delays node 1's TPDO1 by 200 us from SYNC 100 on: in
    # lockstep the controller waits for the cycle's TPDOs, so the run is unchanged, and every
    # application is a FAULT_INJECTION message in the run's log.
    import lcm

    rules = tmp_path / "rules.toml"
    rules.write_text(
        '[[rule]]\nname = "node 1 TPDO1 late"\ndirection = "to_controller"\ncob_id = 0x181\n'
        'from_sync = 100\naction = "delay"\ndelay_us = 200\n'
    )
    out = tmp_path / "run"
    cmd = ["run", "--clock", "lockstep", "--duration", "0.5", "--faults", str(rules)]
    r = stewart_hil_cli(*cmd, "--out", str(out), "--no-plots")
    assert r.returncode == 0, r.stdout + r.stderr
    fb = json.loads((out / "logs" / "faultbridge.json").read_text())
    applied = fb["rules"][0]["applied"]
    ctl = json.loads((out / "logs" / "controller.json").read_text())
    # From SYNC 100 to the last TPDO1 of node 1 the plant sent (it stops with the controller).
    assert ctl["state"] == "stopped" and not ctl["reaction"]
    assert 0 < applied <= ctl["cycles"] - 99
    assert f"fault bridge: node 1 TPDO1 late x{applied}" in r.stdout
    # --no-plots: the same summary and log, no PNG (the first test checks the plots).
    assert (out / "summary.md").stat().st_size > 0 and not list(out.glob("*.png"))
    assert "(no plots: --no-plots)" in r.stdout
    log = lcm.EventLog(str(out / "rig.lcmlog"), "r")
    injections = [ev for ev in log if ev.channel == "FAULT_INJECTION"]
    assert len(injections) == applied
    assert fb["send_failures"] == fb["kernel_drops"] == 0
    assert fb["to_plant"]["forwarded"] == fb["to_plant"]["received"]
