"""A stall of the whole rig (docs/control.md "Stalls"): the controller misses grid points while
the platform moves on under the force the drives keep applying, and in the late cycle some
TPDOs miss their deadline, as after the guest's freezes in the realtime soak. The law runs those
legs on the estimate carried over the missed periods (CtcController::coast), not on the last
length received. In the SIL (`stewart-sil --stall`, lockstep, deterministic), at the guest's
50 Hz settings, each run compared with the one whose stall has every TPDO on time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stewart_hil.paths import run_sil_variant
from stewart_hil.rig import GUEST_RT

AT_S = 1.7  # on the circle at full speed (its ramp ends at 1 s)
LATE = "3456"  # the hour-long soak's cycle 11 129: the TPDOs of nodes 3-6 missing after a stall
LATE_LEGS = [int(c) - 1 for c in LATE]


def _sil(tmp: Path, stall: str) -> tuple[dict, np.ndarray]:
    tmp.mkdir(parents=True, exist_ok=True)
    csv = tmp / "run.csv"
    args = ["--trajectory", "circle", "--duration", "3", "--csv", str(csv), "--stall", stall]
    r = run_sil_variant(tmp, dict(GUEST_RT), args, timeout_s=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), np.genfromtxt(
        csv, delimiter=",", names=True, dtype=None, encoding=None
    )


def _legs(a: np.ndarray, name: str) -> np.ndarray:
    return np.column_stack([a[f"{name}{i}"] for i in range(1, 7)])


# The guest's stalls that ended realtime soaks: truth gaps of 54-86 ms (docs/reliability.md
# "Soak"), 2.7-4.3 periods at 50 Hz: up to 4 missed periods.
@pytest.mark.parametrize("periods", [1, 2, 3, 4])
def test_late_tpdos_after_a_stall_run_on_the_estimate_carried_over_it(tmp_path, periods):
    on_time, a = _sil(tmp_path / "on-time", f"{AT_S}:{periods}")
    late, b = _sil(tmp_path / "late", f"{AT_S}:{periods}:{LATE}")
    # The runs differ only from the late cycle on: bit for bit the same before it.
    k = int(np.flatnonzero(b["tpdo_missing"] != 0)[0])
    assert b["tpdo_missing"][k] == sum(1 << i for i in LATE_LEGS)
    assert np.diff(b["t_s"][k - 1 : k + 1])[0] == pytest.approx((periods + 1) * 0.02)
    La, Lb = _legs(a, "L"), _legs(b, "L")
    assert np.array_equal(La[:k], Lb[:k])
    # The late legs' lengths the law ran on against the measured ones of the on-time run (the
    # truth at that SYNC to the 0.1 um count). The last length received, which the law took
    # before, is off by the leg's whole motion over the gap, (periods + 1) T v; the carried
    # estimate only by what the period's accelerations miss over it, second order in the gap:
    # measured 0.023-0.074 of the motion at 1-4 missed periods. The bound, a quarter, separates
    # the two (the last length is off by all of it) with 3.4 times the worst measured.
    truth, carried, stale = La[k, LATE_LEGS], Lb[k, LATE_LEGS], Lb[k - 1, LATE_LEGS]
    motion, err = np.abs(truth - stale), np.abs(carried - truth)
    print(
        f"{periods} missed: motion over the gap {motion.max() * 1e6:.0f} um, carried estimate "
        f"off by {err.max() * 1e6:.1f} um, at most {np.max(err / motion):.3f} of a leg's motion"
    )
    assert np.all(err <= 0.25 * motion), (err, motion)
    # The outcome: no reaction, no force-limited cycle (the soak's stop began with two), and the
    # tracking error within the on-time run's plus the estimate's error (a length wrong by e for
    # one cycle moves a critically damped loop by less than e).
    assert not late["reaction"], late
    assert late["saturated_cycles"] == 0, late
    assert late["max_error_m"] <= on_time["max_error_m"] + err.max(), (late, on_time)


# GUEST_RT's tolerance for TPDOs missing in a row (supervisor.missing_tpdo_cycles).
N_MISSING = int(GUEST_RT["missing_tpdo_cycles"])


@pytest.mark.parametrize("late_cycles", [N_MISSING - 1, N_MISSING])
def test_stalls_back_to_back_count_toward_the_missing_tpdo_tolerance(tmp_path, late_cycles):
    # A stall of 3 periods, then stalls of 0 periods: the same four TPDOs late in `late_cycles`
    # cycles in a row. The carried estimate is no measurement: within the tolerance no reaction,
    # at it the missing-TPDO reaction, in the cycle the last late one makes N_MISSING in a row.
    stalls = [f"{AT_S}:3:{LATE}"] + [f"{AT_S}:0:{LATE}"] * (late_cycles - 1)
    tmp_path.mkdir(parents=True, exist_ok=True)
    csv = tmp_path / "run.csv"
    args = ["--trajectory", "circle", "--duration", "3", "--csv", str(csv)]
    for st in stalls:
        args += ["--stall", st]
    r = run_sil_variant(tmp_path, dict(GUEST_RT), args, timeout_s=300)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    a = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding=None)
    late = np.flatnonzero(a["tpdo_missing"] == sum(1 << i for i in LATE_LEGS))
    k = int(late[0])
    assert list(late[:late_cycles]) == list(range(k, k + late_cycles)), late
    assert js["stalled_periods"] == 3 and js["stalls"] == late_cycles, js
    if late_cycles < N_MISSING:
        assert not js["reaction"], js
    else:
        assert js["reaction"] and js["cause"] == "missing TPDO", js
        assert js["latched_cycle"] == int(a["cycle"][k + N_MISSING - 1]), js


def test_a_stall_before_the_one_given_before_it_is_refused(tmp_path):
    args = ["--duration", "0.1", "--stall", "1.7:3", "--stall", "1.6:1"]
    r = run_sil_variant(tmp_path, {}, args, timeout_s=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "--stall '1.6:1': AT_S is before the --stall given before it" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "text,why",
    [
        ("1.7", "no PERIODS"),
        ("x:3", "AT_S must be a time >= 0 s"),
        ("1.7:-1", "PERIODS must be an integer 0..1000"),
        ("1.7:3:7", "node '7' is not 1..6"),
        ("1.7:3:", "NODES is empty"),
    ],
)
def test_a_malformed_stall_is_refused_naming_it(tmp_path, text, why):
    r = run_sil_variant(tmp_path, {}, ["--duration", "0.1", "--stall", text], timeout_s=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert f"--stall '{text}': {why}" in r.stderr, r.stderr
    assert "expected AT_S:PERIODS[:NODES]" in r.stderr, r.stderr
    assert r.stdout == ""
