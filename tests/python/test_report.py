"""`stewart-hil report` on synthetic LCM logs of known content: the known figures come out; a
truncated log still yields the events before the damage and says so; a file that is no LCM log
or holds no controller telemetry is refused with its name and the reason."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import lcm
import numpy as np
import pytest
from stewart_hil import report
from stewart_hil.paths import import_lcm_types

N = 200
E_UM = 2.0  # leg 3's tracking error in the synthetic log [um]


def write_log(path: Path, n: int = N) -> None:
    """n cycles: 3 enabling, then running; L_ref(k-1) - L(k) is 2 um on leg 3, 0 elsewhere;
    the wake-up latency of cycle k is k us; the peak force 1200 N at cycle 100."""
    types = import_lcm_types()
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for k in range(1, n + 1):
        m = types.controller_status_t()
        m.utime = 1_000_000 + 2000 * k
        m.seq = k - 1
        m.cycle = k
        m.run_state = 1 if k <= 3 else 2
        m.t_s = -1.0 if k <= 3 else (k - 4) * 0.002
        m.leg_length_m = [0.5] * 6
        ref = [0.5] * 6
        ref[2] = 0.5 + E_UM * 1e-6
        m.leg_length_ref_m = ref
        m.force_cmd_n = [1200.0 if k == 100 else 100.0] + [0.0] * 5
        m.wakeup_latency_ns = 1000 * k
        m.tpdo_last_after_sync_ns = 300_000
        m.compute_ns = 50_000
        m.overruns = 1 if k > 150 else 0
        log.write_event(m.utime, "CONTROLLER_STATUS", m.encode())
    log.close()


def test_report_of_a_known_log_gives_the_known_figures(tmp_path):
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    s = report.report(log, tmp_path / "out")
    assert s["cycles"] == N and s["running_cycles"] == N - 3
    # 6 legs, one of them 2 um off on every consecutive running pair: rms = 2 / sqrt(6) um.
    assert s["rms_error_um"] == pytest.approx(E_UM / np.sqrt(6), rel=1e-6)
    assert s["max_error_um"] == pytest.approx(E_UM, rel=1e-6)
    assert s["peak_force_N"] == 1200.0
    assert s["overruns"] == 1 and s["final_state"] == "running" and not s["reaction"]
    # Latencies 1..200 us over the enabling and running cycles: the median is 100.5 us.
    assert s["wakeup_latency_p50_us"] == pytest.approx(100.5)
    assert s["tpdo_after_sync_p99_us"] == pytest.approx(300.0)
    assert s["sync_period_mean_ms"] == pytest.approx(2.0)
    for name in ("summary.json", "summary.md", "tracking.png", "platform_and_latency.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    # The command prints what the function computed.
    r = subprocess.run(
        [sys.executable, "-m", "stewart_hil.cli", "report", str(log), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == report.summary_text(s)


def test_a_truncated_log_yields_the_events_before_the_damage(tmp_path):
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    data = log.read_bytes()
    cut = tmp_path / "cut.lcmlog"
    cut.write_bytes(data[: len(data) * 2 // 3])
    s = report.read_log(cut)
    assert 100 <= s.cycle.size < N and list(s.cycle) == list(range(1, s.cycle.size + 1))
    summary = report.summarize(s)
    assert f"after {s.cycle.size} good events" in summary["log_damage"], summary["log_damage"]
    assert "log damaged" in report.summary_text(summary)
    assert summary["rms_error_um"] == pytest.approx(E_UM / np.sqrt(6), rel=1e-6)
    # Damage in the middle: the events before it, and where it stopped.
    bad = tmp_path / "bad.lcmlog"
    bad.write_bytes(data[: len(data) // 2] + b"\0" * 50 + data[len(data) // 2 + 50 :])
    s = report.read_log(bad)
    assert 0 < s.cycle.size < N // 2 + 1 and s.damage, (s.cycle.size, s.damage)


def test_a_corrupt_or_empty_log_is_refused_with_the_reason(tmp_path):
    junk = tmp_path / "junk.lcmlog"
    junk.write_bytes(b"this is not an LCM log\n" * 100)
    with pytest.raises(report.LogError, match="junk.lcmlog"):
        report.read_log(junk)
    r = subprocess.run(
        [sys.executable, "-m", "stewart_hil.cli", "report", str(tmp_path / "missing.lcmlog")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "missing.lcmlog: no such log file" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
