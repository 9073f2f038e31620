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
from stewart_hil.rig.guest import GUEST_RT

AT_S = 1.7  # on the circle at full speed (its ramp ends at 1 s)
LATE = "3456"  # the hour-long soak's cycle 11 129: the TPDOs of nodes 3-6 missing after a stall
LATE_LEGS = [int(c) - 1 for c in LATE]


def _sil(tmp: Path, *stalls: str, settings: dict | None = None) -> tuple[dict, np.ndarray]:
    """stewart-sil on the circle for 3 s at GUEST_RT (or `settings`) with each `--stall` given:
    the summary, the CSV."""
    tmp.mkdir(parents=True, exist_ok=True)
    csv = tmp / "run.csv"
    args = ["--trajectory", "circle", "--duration", "3", "--csv", str(csv)]
    for st in stalls:
        args += ["--stall", st]
    r = run_sil_variant(tmp, dict(GUEST_RT if settings is None else settings), args, timeout_s=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), np.genfromtxt(
        csv, delimiter=",", names=True, dtype=None, encoding=None
    )


def _legs(a: np.ndarray, name: str) -> np.ndarray:
    return np.column_stack([a[f"{name}{i}"] for i in range(1, 7)])


# The guest's stalls that can end a realtime soak: truth gaps of 54-86 ms (docs/soak.md),
# 2.7-4.3 periods at 50 Hz: up to 4 missed periods.
@pytest.mark.parametrize("periods", [1, 2, 3, 4])
def test_late_tpdos_after_a_stall_run_on_the_estimate_carried_over_it(tmp_path, periods):
    on_time, a = _sil(tmp_path / "on-time", f"{AT_S}:{periods}")
    late, b = _sil(tmp_path / "late", f"{AT_S}:{periods}:{LATE}")
    every, c = _sil(tmp_path / "all-late", f"{AT_S}:{periods}:123456")
    # The runs differ only from the late cycle on: bit for bit the same before it.
    k = int(np.flatnonzero(b["tpdo_missing"] != 0)[0])
    assert b["tpdo_missing"][k] == sum(1 << i for i in LATE_LEGS)
    assert c["tpdo_missing"][k] == 0x3F
    assert np.diff(b["t_s"][k - 1 : k + 1])[0] == pytest.approx((periods + 1) * 0.02)
    La, Lb, Lc = _legs(a, "L"), _legs(b, "L"), _legs(c, "L")
    assert np.array_equal(La[:k], Lb[:k]) and np.array_equal(La[:k], Lc[:k])
    # In a cycle with a TPDO missing the law runs every leg on the estimate, the measured ones
    # too (a consistent state, not a mix of new and carried lengths: fed the mix, two such
    # cycles in a row gave a force-limited command, docs/control.md "Stalls"), so its command is
    # the one of the run whose six TPDOs were all late, bit for bit.
    assert np.array_equal(_legs(b, "f_cmd")[k], _legs(c, "f_cmd")[k])
    # The carried estimate (every leg's, from the all-late run) against the measured lengths of
    # the on-time run (the truth at that SYNC to the 0.1 um count). The last length received,
    # which the law took before, is off by the leg's whole motion over the gap, (periods + 1) T
    # v; the carried estimate only by what the period's accelerations miss over it, second order
    # in the gap: measured 0.023-0.074 of a late leg's motion at 1-4 missed periods, and every
    # leg's error 0.03-0.10 of the largest leg motion (leg 1, near a turning point of the
    # circle, moves 50-180 um, so its own ratio says nothing). The bound, a quarter, separates
    # the two (the last length is off by all of it) with 2.7 times the worst measured.
    truth, carried, stale = La[k], Lc[k], La[k - 1]
    motion, err = np.abs(truth - stale), np.abs(carried - truth)
    ratio_late = np.max(err[LATE_LEGS] / motion[LATE_LEGS])
    print(
        f"{periods} missed: motion over the gap {motion.max() * 1e6:.0f} um, carried estimate "
        f"off by {err.max() * 1e6:.1f} um ({err.max() / motion.max():.3f} of the largest "
        f"motion), at most {ratio_late:.3f} of a late leg's motion"
    )
    assert ratio_late <= 0.25, (err, motion)
    assert err.max() <= 0.25 * motion.max(), (err, motion)
    # The outcome: no reaction, no force-limited cycle (the soak's stop began with two), and the
    # tracking error within the on-time run's plus the estimate's error (every leg's length wrong
    # by at most e for one cycle moves a critically damped loop by less than e).
    for run in (late, every):
        assert not run["reaction"], run
        assert run["saturated_cycles"] == 0, run
        assert run["max_error_m"] <= on_time["max_error_m"] + err.max(), (run, on_time)


# Stalls back to back (the same AT_S again: the next stall right after the cycle that ended the
# one before), two late cycles in a row, within the tolerance below. Fed a mix of measured and
# carried lengths, each of these gave one force-limited command in the cycle the late legs came
# back (leg 6 at -1500 N where the cycles around it had -1123 N; the realtime soak met such a
# chain and ended in a stop of centimetres, docs/soak.md).
@pytest.mark.parametrize(
    "stalls",
    [
        [f"{AT_S}:3:{LATE}", f"{AT_S}:0:{LATE}"],
        [f"{AT_S}:3:{LATE}", f"{AT_S}:3:{LATE}"],
    ],
)
def test_two_late_cycles_in_a_row_give_no_force_limited_command(tmp_path, stalls):
    js, a = _sil(tmp_path / "stalls", *stalls)
    assert np.count_nonzero(a["tpdo_missing"]) == 2, a["tpdo_missing"]
    assert not js["reaction"], js
    assert js["saturated_cycles"] == 0, js
    # The largest command stays that of the run without a stall: the circle's own peak.
    base, _ = _sil(tmp_path / "no-stall", f"{AT_S}:0")
    assert js["peak_force_N"] == base["peak_force_N"], (js, base)


# The hour-long realtime soak's cycle 51426 (docs/soak.md): nodes 5 and 6 answered
# SYNC k after SYNC k+1 had gone out, and their answers to k+1 came after the cycle had closed.
# `judged`: the late answers lie far enough from the prediction for k+1 to be told from fresh
# ones (more than 4 r, r the largest error of the prediction over the legs measured at k); after
# a stall of 3 periods the carried estimate's r is too large for that, with all six late there is
# no measured leg to know r by.
@pytest.mark.parametrize(
    "settings,periods,nodes,judged",
    [
        (GUEST_RT, 0, "56", True),
        (GUEST_RT, 2, "56", True),
        (GUEST_RT, 0, "3456", True),
        (GUEST_RT, 3, "3456", False),
        (GUEST_RT, 0, "123456", False),
        ({}, 0, "56", True),  # config/rig.toml as it is: 500 Hz
    ],
    ids=["50Hz-56", "50Hz-stall2-56", "50Hz-3456", "50Hz-stall3-3456", "50Hz-all", "500Hz-56"],
)
def test_a_late_answer_that_crossed_the_next_sync_is_not_taken_for_that_cycles(
    tmp_path, settings, periods, nodes, judged
):
    # The same late answers once after the next SYNC (`after-sync`), once before it: the first
    # the controller must judge by its position (a TPDO carries no SYNC counter), the second it
    # cannot take for the next cycle's. That next cycle's own answers come after its law.
    cross, a = _sil(tmp_path / "across", f"{AT_S}:{periods}:{nodes}:after-sync", settings=settings)
    before, b = _sil(
        tmp_path / "before", f"{AT_S}:{periods}:{nodes}", f"{AT_S}:0:{nodes}", settings=settings
    )
    mask = sum(1 << (int(c) - 1) for c in nodes)
    k = int(np.flatnonzero(a["tpdo_missing"] != 0)[0])
    assert list(b["tpdo_missing"][k : k + 3]) == [mask, mask, 0], b["tpdo_missing"][k : k + 3]
    La, Lb = _legs(a, "L"), _legs(b, "L")
    if judged:
        # Each late answer recognised as one: it makes up for its miss (no conflict) and the
        # cycle goes on waiting; here its own answer never comes in time, so it is missing.
        assert cross["late_tpdos"] == len(nodes) and cross["conflicting_tpdos"] == 0, cross
        assert list(a["tpdo_missing"][k : k + 3]) == [mask, mask, 0], a["tpdo_missing"][k : k + 3]
        assert np.array_equal(La, Lb)
    else:
        # Taken as the cycle's (the supervisor sees a length a period old), with the law on the
        # estimate: only that cycle's measured lengths differ.
        assert cross["late_tpdos"] == 0, cross
        assert list(a["tpdo_missing"][k : k + 3]) == [mask, 0, 0], a["tpdo_missing"][k : k + 3]
        rows = np.ones(len(La), dtype=bool)
        rows[k + 1] = False
        assert np.array_equal(La[rows], Lb[rows])
    assert before["late_tpdos"] == 0, before
    # Either way the law ran the cycle on the estimate, as when the answers came before the
    # SYNC: every command of the two runs bit for bit the same. Taken as the cycle's answers with
    # the law on them (the code before this test), the one-period-old lengths next to new ones
    # made the law command the force limit on legs 1 and 6 at 50 Hz (1500 and -1500 N, as in the
    # soak; 461 N off this command for nodes 5 and 6).
    assert np.array_equal(_legs(a, "f_cmd"), _legs(b, "f_cmd"))
    assert cross["saturated_cycles"] == 0, cross
    # Two cycles in a row missing: a reaction where that is the tolerance (500 Hz), none at 50 Hz.
    tolerance = int(settings.get("missing_tpdo_cycles", 2))  # config/rig.toml's 2
    if judged:
        assert bool(cross["reaction"]) == (tolerance <= 2), cross
        assert cross["reaction"] == before["reaction"], (cross, before)
    else:
        assert not cross["reaction"], cross


# GUEST_RT's tolerance for TPDOs missing in a row (supervisor.missing_tpdo_cycles).
N_MISSING = int(GUEST_RT["missing_tpdo_cycles"])


@pytest.mark.parametrize("late_cycles", [N_MISSING - 1, N_MISSING])
def test_stalls_back_to_back_count_toward_the_missing_tpdo_tolerance(tmp_path, late_cycles):
    # A stall of 3 periods, then stalls of 0 periods: the same four TPDOs late in `late_cycles`
    # cycles in a row. The carried estimate is no measurement: within the tolerance no reaction,
    # at it the missing-TPDO reaction, in the cycle the last late one makes N_MISSING in a row.
    stalls = [f"{AT_S}:3:{LATE}"] + [f"{AT_S}:0:{LATE}"] * (late_cycles - 1)
    js, a = _sil(tmp_path, *stalls)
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
        ("1.7:3:56:now", "WHEN must be after-sync"),
    ],
)
def test_a_malformed_stall_is_refused_naming_it(tmp_path, text, why):
    r = run_sil_variant(tmp_path, {}, ["--duration", "0.1", "--stall", text], timeout_s=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert f"--stall '{text}': {why}" in r.stderr, r.stderr
    assert "expected AT_S:PERIODS[:NODES[:after-sync]]" in r.stderr, r.stderr
    assert r.stdout == ""
