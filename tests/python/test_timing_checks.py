"""The timing tier's checks on synthetic figures (native, no guest): each check passes on a
point within its bound and fails on one just outside it; the late-fraction margin is the
derived one; a SYNC train with a catch-up burst is caught from kernel timestamps; the timing
rig file carries the rate's settings."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from stewart_hil.experiments import procview, timing, timing_run
from stewart_hil.logs import canlog


def good_point() -> timing.Point:
    return timing.Point(
        env="test",
        rate_hz=50.0,
        load=False,
        fd=False,
        cycles=1000,
        cyc_p99_us=1000.0,
        ctl_p99_us=1000.0,
        cyc_late_fraction=0.01,
        ctl_wake_late_fraction=0.01,
        missed_fraction=0.01,
        grid_periods=1000,
        ctl_sched=[f"FIFO {timing.PRIORITY}", f"FIFO {timing.PRIORITY}"],
        cpu_percent={
            "before": {"controller": 25.0},
            "run": {"controller": 25.0},
            "after": {"controller": 25.0},
        },
    )


def failing(pt: timing.Point, **kw) -> list[str]:
    """The checks `pt` fails."""
    return [v.check for v in timing.evaluate(pt, **kw) if not v.ok]


def test_the_late_margin_is_one_quantum_plus_three_pooled_sigma():
    # Controller 1 %, baseline 0 %, n = 1000, single misses: pooled p = 0.5 %:
    # 1/1000 + 3 sqrt(2 * 0.005 * 0.995 / 1000) = 0.001 + 0.009465.
    m = timing.late_margin(0.01, 0.0, 1000)
    assert m == pytest.approx(0.001 + 3 * math.sqrt(2 * 0.005 * 0.995 / 1000))
    # A variance factor of 5 (runs of 3 far apart) widens the spread by sqrt(5).
    m5 = timing.late_margin(0.01, 0.0, 1000, factor=5.0)
    assert m5 - 0.001 == pytest.approx((m - 0.001) * math.sqrt(5))
    # Neither side late: one sample's worth of noise (p = 1/n) is still allowed.
    assert timing.late_margin(0.0, 0.0, 1000) == pytest.approx(
        0.001 + 3 * math.sqrt(2 * 0.001 * 0.999 / 1000)
    )
    # A single freeze of 3 periods against a clean baseline passes; 20 % (the negative
    # control's order) against the same baseline does not.
    assert 0.003 <= timing.late_margin(0.003, 0.0, 1000, factor=5.0)
    assert 0.2 > timing.late_margin(0.2, 0.0, 1000, factor=3.0)


def test_the_miss_factor_is_that_of_a_two_state_markov_chain():
    # Isolated misses far apart: no correlation, factor 1.
    iso = np.zeros(1000, dtype=int)
    iso[::100] = 1
    assert timing.miss_factor(iso) == pytest.approx((1 - 1 / 99) / (1 + 1 / 99), abs=0.05)
    assert timing.miss_factor(iso) >= 1.0
    # Runs of 3 misses every 100 periods: L = 3, M = 97: l = 1 - 1/3 - 1/97, f ~ 2 L - 1 = 5.
    runs = np.zeros(1000, dtype=int)
    for k in range(0, 1000, 100):
        runs[k : k + 3] = 1
    lag = 1 - 1 / 3 - 1 / 97
    assert timing.miss_factor(runs) == pytest.approx((1 + lag) / (1 - lag))
    # Saturated (misses nearly always, the rare hit alone): factor 1, not a huge one.
    sat = np.ones(1000, dtype=int)
    sat[::50] = 0
    assert timing.miss_factor(sat) == 1.0
    assert timing.miss_factor(np.zeros(10, dtype=int)) == 1.0


def test_each_check_passes_within_and_fails_outside_its_bound():
    assert failing(good_point()) == []
    pt = good_point()
    pt.ctl_p99_us = timing.K_P99 * pt.cyc_p99_us + 1  # 1 us over k x the baseline
    assert failing(pt) == ["p99 wake-up latency <= k x cyclictest p99"]
    pt = good_point()
    # The margin depends on the controller's own fraction (pooled): find the smallest failing.
    f = 0.01
    while f <= 0.01 + timing.late_margin(f, 0.01, 1000):
        f += 1e-4
    pt.ctl_wake_late_fraction = f - 1e-4
    assert failing(pt) == [], "just inside"
    pt.ctl_wake_late_fraction = f
    assert failing(pt) == ["late wake-up fraction <= cyclictest's late fraction + margin"]
    # Skipped periods (missed incl. skipped) are reported, not asserted in the guest: the
    # cycle's own work pushed past the next deadline is not what a wake-up baseline measures.
    pt = good_point()
    pt.missed_fraction = 0.5
    assert failing(pt) == []
    pt = good_point()
    pt.sync_closer_than_half = 1
    assert failing(pt) == ["no two SYNCs closer than half a period"]
    pt = good_point()
    pt.bridge_own_drops = 1
    assert failing(pt) == ["zero kernel drops"]


def test_the_periodic_and_the_cpu_checks_fail_just_outside_their_bounds():
    pt = good_point()
    pt.periodic_z = timing.K_PERIODIC
    assert failing(pt) == []
    pt.periodic_z += 0.01
    assert failing(pt) == ["no phase of a period of cycles wakes up later than the rest"]
    pt = good_point()
    pt.cpu_percent["run"]["controller"] = 25.0 * timing.K_CPU
    assert failing(pt) == []
    pt.cpu_percent["run"]["controller"] *= 1.001
    assert failing(pt) == ["CPU time <= k x the traffic source's"]
    pt.cpu_percent = {}  # not measured: not passed
    assert failing(pt) == ["CPU time <= k x the traffic source's"]
    pt.baseline = "idle"  # no traffic source to compare with
    assert failing(pt) == []


def test_the_loop_must_run_at_the_controllers_fifo_priority_as_the_kernel_has_it():
    for sched in (["OTHER", f"FIFO {timing.PRIORITY}"], [f"FIFO {timing.PRIORITY - 1}"], []):
        pt = good_point()
        pt.ctl_sched = sched
        assert failing(pt) == [
            f"the controller's loop runs SCHED_FIFO {timing.PRIORITY} as the kernel has it"
        ], sched
    # The kernel's view of this process: a test process runs SCHED_OTHER, one entry per thread.
    import os
    import threading

    ev = threading.Event()
    t = threading.Thread(target=ev.wait)
    t.start()
    try:
        got = procview.thread_sched(os.getpid())
    finally:
        ev.set()
        t.join()
    assert len(got) >= 2 and set(got) == {"OTHER"}, got
    assert procview.thread_sched(2**22 + 12345) == []  # gone: nothing, no error


def test_a_periodic_excess_is_found_at_its_period_and_phase():
    rng = np.random.default_rng(1)
    # Heavy-tailed latencies like the guest's (log-normal, median 350 us): no phase stands out.
    wake = rng.lognormal(np.log(350.0), 0.8, 1000)
    z0, *_ = timing.periodic_excess(wake)
    # 1 ms more in every 10th cycle (phase 9): the tests/timing shim's sleep.
    slept = wake.copy()
    slept[9::10] += 1000.0
    z, period, phase, excess = timing.periodic_excess(slept)
    # Found at 10 or at a divisor (every 5th from 4 holds the slept cycles as half of its own).
    assert 10 % period == 0 and phase == 9 % period and excess > 400.0, (period, phase, excess)
    assert z > 5 * z0, (z, z0)
    # Too few cycles for the longest period: nothing is judged.
    assert timing.periodic_excess(wake[:99])[0] == 0.0


def test_the_rt_profile_holds_skips_to_the_baseline_and_its_p99_bound_is_the_sampling_ones():
    # The p99's sampling error at the RT profile's sample counts (20 s at 500 Hz and 1 kHz):
    # rel. error sqrt(0.99 / (0.01 n)) / ln(100); log ratio sqrt(2) x that; z(0.995) = 2.5758.
    for n, want in ((10_000, 1.0819), (20_000, 1.0572)):
        rel = math.sqrt(0.99 / (0.01 * n)) / math.log(100.0)
        assert math.exp(2.5758 * math.sqrt(2) * rel) == pytest.approx(want, abs=1e-4)
        assert timing.p99_ratio_bound_from_sampling(n) == pytest.approx(want, abs=1e-4)
        assert timing.p99_ratio_bound_from_sampling(n) <= timing.K_P99_RT
    pt = good_point()
    pt.profile = timing.PREEMPT_RT.name
    pt.ctl_p99_us = timing.K_P99_RT * pt.cyc_p99_us + 1
    assert failing(pt) == ["p99 wake-up latency <= k x cyclictest p99"]
    pt = good_point()
    pt.missed_fraction = 0.5  # skipped periods count on a real-time kernel
    assert failing(pt) == []
    pt.profile = timing.PREEMPT_RT.name
    assert failing(pt) == [
        "missed fraction incl. skipped periods <= cyclictest's late fraction + margin"
    ]
    assert timing.PREEMPT_RT.points == ((500.0, False), (1000.0, True))
    assert timing.PROFILES[timing.GUEST.name].k_p99 == timing.K_P99


def test_the_profile_is_the_guests_in_the_guest_and_rt_only_on_a_preempt_rt_kernel(monkeypatch):
    monkeypatch.setenv("STEWART_HIL_GUEST", "1")
    assert timing.current_profile() is timing.GUEST
    monkeypatch.delenv("STEWART_HIL_GUEST")
    monkeypatch.setattr(timing, "preempt_rt", lambda: True)
    assert timing.current_profile() is timing.PREEMPT_RT
    monkeypatch.setattr(timing, "preempt_rt", lambda: False)
    assert timing.current_profile() is timing.NATIVE


def test_the_false_alarm_bounds_are_prediction_bounds_of_the_runs(tmp_path):
    # A normal sample's one-sided 1-in-200 prediction bound: mean + t(0.995, N-1) sd
    # sqrt(1 + 1/N); for N = 20, t = 2.861.
    x = np.array([-1.0, 1.0] * 10)
    sd = float(np.std(x, ddof=1))
    assert timing.prediction_bound(x) == pytest.approx(2.861 * sd * math.sqrt(1.05), rel=1e-3)
    # The report reads points.json files back and counts each check's failures.
    pts = []
    for r, ratio in enumerate([0.8, 1.0, 1.2, 2.0], start=1):
        pt = good_point()
        pt.repeat, pt.ctl_p99_us = r, ratio * pt.cyc_p99_us
        pts.append(timing_run._public(pt))
    (tmp_path / "points.json").write_text(json.dumps(pts))
    text = timing.false_alarm_report(timing.load_points([tmp_path]), k=1.5)
    assert "1 x p99 wake-up latency" in text and "0 x late wake-up fraction" in text, text
    assert "max 2.00" in text, text


def test_a_baseline_phase_reads_cpu_time_of_a_live_process():
    import os

    assert procview.cpu_s(os.getpid()) >= 0.0
    assert math.isnan(procview.cpu_s(2**22 + 12345))  # no such process: not a number, no error


def _sync_train(intervals_us: list[float]) -> canlog.Frames:
    ts = np.cumsum([0] + [int(i * 1000) for i in intervals_us]).astype(np.int64) + 10**18
    n = ts.size
    return canlog.Frames(
        ts_ns=ts,
        cob_id=np.full(n, 0x080),
        flags=np.zeros(n, dtype=np.int64),
        data=[bytes([k % 240 + 1]) for k in range(n)],
        seq=np.arange(n),
    )


def test_a_catch_up_burst_is_seen_in_the_kernel_timestamps():
    # 20 ms period; a 45 ms stall, then a clock that catches up: two SYNCs 1 ms apart.
    fr = _sync_train([20000] * 10 + [45000, 1000, 14000] + [20000] * 10)
    b = canlog.bus_summary(fr, canlog.cycles(fr))
    assert b["sync_closer_than_half_period"] == 1
    # A clock that skips instead: 60 ms, then on the grid again; nothing closer than T/2.
    fr = _sync_train([20000] * 10 + [60000] + [20000] * 10)
    assert canlog.bus_summary(fr, canlog.cycles(fr))["sync_closer_than_half_period"] == 0


def test_the_timing_rig_file_carries_the_rate(tmp_path):
    cfg = tomllib.loads(timing_run.timing_config(250.0, False, tmp_path).read_text())
    assert cfg["control"]["rate_hz"] == 250.0 and cfg["control"]["observer_omega_rad_s"] == 200.0
    # TPDO deadline at T/2: drive response = 2 ms - (SYNC 65 us + 6 x TPDO1 115 us).
    assert cfg["controller"]["drive_response_s"] == pytest.approx(0.002 - 755e-6)
    assert cfg["supervisor"]["missing_tpdo_cycles"] == 100000
    assert cfg["plant"]["sync_timeout_periods"] == cfg["plant"]["rpdo_timeout_periods"] == 0
    assert cfg["controller"]["fifo_priority"] == timing.PRIORITY
    traffic = timing_run.timing_config(
        250.0, False, tmp_path / "t", priority=timing.TRAFFIC_PRIORITY
    )
    assert tomllib.loads(traffic.read_text())["controller"]["fifo_priority"] == timing.PRIORITY - 1
    fd = tomllib.loads(timing_run.timing_config(1000.0, True, tmp_path / "fd").read_text())
    assert fd["bus"]["kind"] == "fd" and fd["bus"]["data_bitrate_bps"] == 5_000_000


def test_a_rate_over_the_bus_budget_is_reported_not_run(tmp_path):
    pt = timing_run.run_point(1000.0, False, False, 1.0, tmp_path)
    assert pt.refused.startswith("refused by the bus budget") and pt.bus_load_worst_percent > 100
    assert "refused by the bus budget: load 133.0 % over the 70 % ceiling" in timing.table_row(pt)


def test_two_cyclictest_runs_pool_into_one_histogram():
    from stewart_hil.experiments import cyclictest

    def run(rows: str, mx: int, over: int):
        text = rows + f"\n# Max Latencies: {mx:05d}\n# Histogram Overflows: {over:05d}\n"
        return cyclictest.parse_histogram(text, 20000, 100)

    a = run("000010 000098\n000020 000002", 20, 0)
    b = run("000010 000090\n000030 000009", 25000, 1)
    p = cyclictest.pool(a, b)
    assert p.loops == 200 and p.counts.sum() == 200 and p.max_us == 25000
    # 188 at 10 us, 2 at 20 us, 9 at 30 us, 1 overflow (at the maximum).
    assert (p.p50_us, p.p99_us) == (10.0, 30.0) and p.fraction_above(25) == pytest.approx(0.05)
