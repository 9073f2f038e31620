"""`stewart-hil report` on synthetic LCM logs of known content: the known figures come out; a
truncated log still yields the events before the damage and says so; a file that is no LCM log
or holds no controller telemetry is refused with its name and the reason."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import lcm
import numpy as np
import pytest
from conftest import project_version
from stewart_hil.logs import report
from stewart_hil.paths import ROOT, import_lcm_types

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
        m.period_mean_s, m.period_std_s = 0.002 + 1e-9 * k, 3e-6  # Welford, up to cycle k
        m.exec_mean_s, m.exec_std_s = 50e-6, 2e-6
        log.write_event(m.utime, "CONTROLLER_STATUS", m.encode())
    log.close()


def known_events(tmp_path: Path) -> list[tuple[int, str, bytes]]:
    """The events (time, channel, data) of write_log's known log, to alter or extend."""
    first = tmp_path / "known.lcmlog"
    write_log(first)
    src = lcm.EventLog(str(first), "r")
    events = [(ev.timestamp, ev.channel, ev.data) for ev in src]
    src.close()
    return events


def test_report_without_plots_writes_the_same_summary_and_no_png(tmp_path):
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    with_plots = report.report(log, tmp_path / "with")
    without = report.report(log, tmp_path / "without", plots=False)
    assert without == with_plots
    assert (tmp_path / "without" / "summary.json").read_text() == (
        tmp_path / "with" / "summary.json"
    ).read_text()
    assert not list((tmp_path / "without").glob("*.png"))
    assert list((tmp_path / "with").glob("*.png"))
    assert "![" not in (tmp_path / "without" / "summary.md").read_text()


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
    # The loop statistics are the controller's own at its last cycle (N).
    assert s["loop_period_mean_ms"] == pytest.approx((0.002 + 1e-9 * N) * 1e3)
    assert s["loop_period_std_us"] == pytest.approx(3.0) and s["loop_exec_mean_us"] == 50.0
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


def test_a_lockstep_log_is_reported_as_lockstep(tmp_path):
    """Wake-up latencies of exactly 0 on every cycle are a lockstep run: the summary says so
    and shows no latency figures (the known log above, with latencies k us, is realtime)."""
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    assert report.summarize(report.read_log(log))["clock"] == "realtime"
    types = import_lcm_types()
    zero = tmp_path / "lockstep.lcmlog"
    dst = lcm.EventLog(str(zero), "w", overwrite=True)
    for t, ch, data in known_events(tmp_path):
        m = types.controller_status_t.decode(data)
        m.wakeup_latency_ns = 0
        dst.write_event(t, ch, m.encode())
    dst.close()
    s = report.report(zero, tmp_path / "out")
    assert s["clock"] == "lockstep"
    text = report.summary_text(s)
    assert "lockstep: no wake-up latency" in text and "wake-up latency p50" not in text


def test_progress_lines_give_done_rate_and_eta():
    """The controller's --progress line format (firmware/linux/src/controller_main.cpp) into
    the shown line: percent of the duration, cycles per second between two lines, the ETA at
    that pace; anything else is not a progress line."""
    from stewart_hil.rig import progress

    p = progress.RunProgress(start=0.0)
    first = "stewart-controller: progress: cycle 100, t 0.200 s of 4 s, running\n"
    assert p.line("stewart-controller: cycle 3: enabling -> running") is None
    assert p.line(first).startswith("rig:   5 % (t 0.20 of 4 s), cycle 100, running")
    wall, _, _ = p.last
    p.last = (wall - 2.0, 0, 0.0)  # as if the line before came 2 s earlier at cycle 0, t 0
    shown = p.line(first)
    # 100 cycles and 0.2 s of trajectory in 2 s of wall time: 50 cycles/s, 3.8 s left at 0.1x.
    assert ", cycle 100, 50.0 cycles/s, ETA 38 s, running" in shown, shown


def test_events_of_another_version_of_a_type_are_skipped_and_named(tmp_path):
    # A log from before plant_truth_t gained sync_utime: its PLANT_TRUTH events have another
    # fingerprint. They are skipped and counted, and everything else is read (not taken for
    # damage, which stops the reading).
    types = import_lcm_types()
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    src = lcm.EventLog(str(log), "r")
    events = [(ev.timestamp, ev.channel, ev.data) for ev in src]
    src.close()
    old = bytearray(types.plant_truth_t().encode())
    old[0] ^= 0xFF
    mixed = tmp_path / "old.lcmlog"
    w = lcm.EventLog(str(mixed), "w", overwrite=True)
    for k, (t, ch, data) in enumerate(events):
        w.write_event(t, ch, data)
        if k % 100 == 0:
            w.write_event(t, "PLANT_TRUTH", bytes(old))
    w.close()
    s = report.read_log(mixed)
    assert s.cycle.size == N and not s.damage and s.truth_t_s.size == 0
    n_old = (len(events) + 99) // 100
    assert (
        s.skipped
        == f"{n_old} PLANT_TRUTH events of another version of its type (an older log), skipped"
    )
    assert f"log: {s.skipped}" in report.summary_text(report.summarize(s))
    # The MCAP export the same: the rest written, the older events counted.
    from stewart_hil.logs.mcap_export import export_mcap

    n = export_mcap(mixed, tmp_path / "old.mcap")
    assert n.messages["/controller/status"] == N
    assert n.skipped == {"PLANT_TRUTH (another version of plant_truth_t)": n_old}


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


# A synthetic bus: SYNC every 2 ms (0x1006 = 2000 us written by the master first), the
# interval alternating 2000 +- J us; TPDO1 of nodes 1..6 at 100, 200, ... 600 us after SYNC;
# RPDO1 to nodes 1..6 at 1000..1500 us (margin to the next SYNC: 2000 +- J - 1500 us);
# one frame number left out of the log (a gap the report must count).
M_SYNC = 101
J_US = 30
T0_NS = 1_700_000_000_000_000_000


def _frame(types, ts_ns: int, cob: int, data: bytes, seq: int):
    f = types.can_frame_t()
    f.utime, f.seq, f.kernel_timestamp_ns = ts_ns // 1000, seq, ts_ns
    f.id, f.flags, f.len, f.data = cob, 0, len(data), data
    return f


def write_bus_log(path: Path, lose_seq: int = 500) -> int:
    """Writes the synthetic bus in batches of 16 frames; returns the frames written."""
    import struct

    types = import_lcm_types()
    frames = []
    t = T0_NS
    # SDO download 0x1006:00 = 2000 us (4 bytes) to node 1.
    frames.append(
        (t - 10_000_000, 0x601, bytes([0x23, 0x06, 0x10, 0x00]) + struct.pack("<I", 2000))
    )
    for k in range(M_SYNC):
        frames.append((t, 0x080, bytes([k % 240 + 1])))
        for n in range(1, 7):
            pos = 5_000_000 + 10 * k + n  # 0.5 m + ... in 1e-7 m
            frames.append((t + 100_000 * n, 0x180 + n, struct.pack("<Hi", 0x0237, pos)))
            frames.append(
                (t + 900_000 + 100_000 * n, 0x200 + n, struct.pack("<Hh", 0x000F, 10 * n))
            )
        t += (2000 + (J_US if k % 2 == 0 else -J_US)) * 1000
    log = lcm.EventLog(str(path), "w", overwrite=True)
    seq = 0
    batch = []
    written = 0
    for i, (ts, cob, data) in enumerate(frames):
        if i != lose_seq:
            batch.append(_frame(types, ts, cob, data, i))
            written += 1
        if len(batch) == 16 or i == len(frames) - 1:
            b = types.can_batch_t()
            b.utime, b.seq, b.kernel_drops, b.own_drops = ts // 1000, seq, 0, 0
            b.n, b.frames = len(batch), batch
            log.write_event(b.utime, "CAN_RAW", b.encode())
            seq += 1
            batch = []
    log.close()
    return written


def test_report_of_a_synthetic_bus_gives_the_known_timing(tmp_path):
    log = tmp_path / "bus.lcmlog"
    n = write_bus_log(log)
    s = report.report(log, tmp_path / "out")
    b = s["bus"]
    assert b["frames"] == n and b["frames_missing_from_log"] == 1
    assert b["syncs"] == M_SYNC and b["sync_period_source"] == "0x1006"
    assert b["sync_period_nominal_ms"] == pytest.approx(2.0)
    # Intervals alternate +J, -J: the jitter's std is J, its p1/p99 are -J/+J.
    assert b["sync_jitter_std_us"] == pytest.approx(J_US)
    assert b["sync_jitter_p99_us"] == pytest.approx(J_US) and b["sync_jitter_p01_us"] == -J_US
    assert b["sync_closer_than_half_period"] == 0
    # The last TPDO 600 us after SYNC; the last RPDO 1500 us after it: margin 500 +- J us.
    # The lost frame (index 500 = cycle 38's frames) takes one cycle's completeness away.
    assert b["tpdo_last_after_sync_p50_us"] == pytest.approx(600.0)
    # Margins 500 + J and 500 - J alternate: the median is 500, the 1st percentile 500 - J.
    assert b["rpdo_margin_before_next_sync_p50_us"] == pytest.approx(500.0)
    assert b["rpdo_margin_before_next_sync_p01_us"] == pytest.approx(500.0 - J_US)
    assert b["cycles_without_all_tpdos"] + b["cycles_without_all_rpdos"] == 1
    assert b["drives"] == [1, 2, 3, 4, 5, 6]
    assert "cycles" not in s  # no telemetry in this log: only the bus part
    for name in ("sync_jitter.png", "bus_timing.png", "summary.md"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    assert "| bus.sync_jitter_std_us | 30 |" in (tmp_path / "out" / "summary.md").read_text()


def test_export_writes_the_decoded_series_and_a_candump_log(tmp_path):
    log = tmp_path / "bus.lcmlog"
    n = write_bus_log(log, lose_seq=-1)
    dump = tmp_path / "bus.log"
    lines = report.export(log, tmp_path / "csv", dump)
    assert any(f"{n} frames" in line for line in lines), lines
    text = dump.read_text().splitlines()
    assert len(text) == n
    # The first frame: the SDO at T0 - 10 ms; then SYNC 1 at T0, in candump -l form.
    assert text[0] == "(1699999999.990000) vcan0 601#23061000D0070000"
    assert text[1] == "(1700000000.000000) vcan0 080#01"
    assert text[2] == "(1700000000.000100) vcan0 181#3702414B4C00"
    with (tmp_path / "csv" / "cycles.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == M_SYNC - 1
    assert rows[0]["tpdo_last_after_sync_ns"] == "600000" and rows[0]["n_tpdo"] == "6"
    assert float(rows[0]["position_m_1"]) == pytest.approx(0.5000001)
    assert float(rows[0]["force_per_mille_6"]) == 60.0
    with (tmp_path / "csv" / "frames.csv").open() as fh:
        frames = list(csv.DictReader(fh))
    assert frames[1]["kind"] == "sync" and frames[1]["fields"] == "counter=1"
    assert frames[0]["kind"] == "sdo" and "index=4102" in frames[0]["fields"]
    # The command line: both outputs, and a clear refusal without either.
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "stewart_hil.cli",
            "export",
            str(log),
            "--csv-dir",
            str(tmp_path / "c2"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and (tmp_path / "c2" / "frames.csv").is_file(), r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "stewart_hil.cli", "export", str(log)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--csv-dir DIR, --candump FILE and/or --mcap FILE" in r.stderr


def test_a_truncated_bus_log_keeps_the_frames_before_the_damage(tmp_path):
    log = tmp_path / "bus.lcmlog"
    n = write_bus_log(log, lose_seq=-1)
    data = log.read_bytes()
    cut = tmp_path / "cut.lcmlog"
    cut.write_bytes(data[: len(data) // 2 + 7])
    s = report.read_log(cut)
    # Whole batches of 16 frames survive, in order, and the damage is named.
    assert 0 < s.frames.n < n and s.frames.n % 16 == 0 and s.frames.lost_frames == 0
    assert sorted(s.frames.seq) == list(range(s.frames.n))
    assert "truncated or damaged" in s.damage
    summary = report.summarize(s)
    assert summary["bus"]["frames"] == s.frames.n and "log damaged" in report.summary_text(summary)


def test_the_animation_draws_the_models_geometry_and_every_frame(tmp_path):
    """The animation's own kinematics (for drawing) are the model's: its leg lengths at a pose
    equal `stewart-model ik` to 1e-12 m, and its FK inverts them. A log with telemetry and
    plant truth renders FPS frames per second of plant time into one video."""
    from stewart_hil import model
    from stewart_hil.logs import animate

    p = model.params()
    a, b = np.array(p["a"]), np.array(p["b"])
    pose = np.array([0.004, -0.003, 0.40, 0.01, -0.02, 0.015])
    L = animate._lengths(pose, a, b)
    assert np.max(np.abs(L - np.array(model.ik(pose)["L"]))) < 1e-12
    back = animate.pose_from_lengths(L, np.array(p["home"]), a, b)
    assert np.max(np.abs(back - pose)) < 1e-9

    events = known_events(tmp_path)
    types = import_lcm_types()
    log = tmp_path / "rig.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    for k, (t, ch, data) in enumerate(events):
        w.write_event(t, ch, data)
        m = types.controller_status_t.decode(data)
        truth = types.plant_truth_t()
        truth.utime, truth.t_s = m.utime + 1, 0.002 * k
        truth.pose_m_rad = list(p["home"])
        truth.force_applied_n = [100.0 * (j - 3) for j in range(6)]
        w.write_event(t + 1, "PLANT_TRUTH", truth.encode())
    w.close()
    path = animate.animate(log, tmp_path / "anim", seconds=0.3)
    assert path.stat().st_size > 0
    if path.suffix == ".mp4":
        probe = subprocess.run(
            [
                "ffprobe",
                "-v",
                "error",
                "-count_frames",
                "-select_streams",
                "v:0",
                "-show_entries",
                "stream=nb_read_frames",
                "-of",
                "csv=p=0",
                str(path),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        assert int(probe.stdout.strip()) == round(0.3 * animate.FPS)


def test_a_log_without_plant_truth_draws_the_controllers_fk_and_says_so(tmp_path):
    # A run on external drives: CONTROLLER_STATUS only (write_log has no PLANT_TRUTH).
    from stewart_hil.logs import animate

    log = tmp_path / "rig.lcmlog"
    write_log(log)
    summary = report.report(log, tmp_path / "rep")
    assert summary["plant_truth_messages"] == 0
    assert summary["pose_source"] == "controller FK (no plant truth)"
    assert "platform pose: controller FK (no plant truth)" in report.summary_text(summary)
    s = report.read_log(log)
    fk = animate.fk_as_truth(s)
    assert (fk.truth_pose == s.pose).all() and (fk.truth_force == s.f_cmd).all()
    assert fk.truth_t_s[0] == 0 and fk.truth_t_s[-1] == (s.utime_us[-1] - s.utime_us[0]) * 1e-6
    path = animate.animate(log, tmp_path / "anim", seconds=0.2)
    assert path.stat().st_size > 0


def test_the_verdict_names_each_problem_and_the_summary_starts_with_it(tmp_path):
    # The known log ends while running, with one overrun: two problems, in words.
    log = tmp_path / "rig.lcmlog"
    write_log(log)
    s = report.report(log, tmp_path / "out")
    assert s["verdict"] == "problem"
    assert s["verdict_reasons"] == ["ended in state running, not stopped", "1 overruns"]
    text = report.summary_text(s)
    assert text.splitlines()[0] == (
        "verdict: PROBLEM: ended in state running, not stopped; 1 overruns"
    )
    # A clean run's figures (the same log's, with the end and the overrun as a clean run has
    # them) and its processes: ok, and each process problem named.
    clean = {**s, "final_state": "stopped", "overruns": 0}
    assert report.verdict(clean) == []
    assert report.verdict_line(clean).startswith(f"verdict: ok ({N - 3} running cycles")
    ctl = {"allocations_in_tick": 2, "kernel_drops": 0, "cycles": 10, "lcm_published": 9}
    assert report.verdict({**clean, "processes": {"controller": ctl}}) == [
        "2 allocations in the tick",
        "telemetry of 1 cycles unpublished",
    ]
    # A reaction is a problem, except under injected faults (the bridge among the processes).
    reacted = {**clean, "reaction": True, "reaction_cause": "missing TPDO"}
    assert report.verdict(reacted) == ["the supervisor reacted (missing TPDO)"]
    assert report.verdict({**reacted, "processes": {"faultbridge": {}}}) == []
    # Paths in the summary are names in the run folder; one outside it stays as given.
    assert s["files"] == {"log": str(log)}
    inside = report.report(log, tmp_path, plots=False)
    assert inside["files"] == {"log": "rig.lcmlog"}
    assert str(tmp_path) not in (tmp_path / "summary.md").read_text()


def test_provenance_is_this_checkouts_commit_and_the_command(tmp_path):
    from stewart_hil import provenance

    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    p = provenance.provenance(["run", "--duration", "1", "--out", "a b"])
    assert p["commit"].removesuffix("-dirty") == head
    assert p["command"] == "stewart-hil run --duration 1 --out 'a b'"
    assert p["version"] == project_version()
