"""Lengths the supervisor doubts are not acted on (docs/control.md "Doubted lengths"): a frozen
count at speed runs on the prediction from its first frozen cycle, as a leg whose TPDO is lost
does, and in a cycle with an implausible length (a corrupted 0x6064) the command in flight goes
on. In the SIL (lockstep, deterministic), each compared with a run that differs only in the
fault."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stewart_hil.paths import run_sil_variant
from stewart_hil.rig.guest import GUEST_RT_SLOW_PEER

COUNT_M = 1e-7  # drive.encoder_resolution_m of config/rig.toml
AT_S = 1.7  # on the circle at full speed (its ramp ends at 1 s)


def _sil(
    tmp: Path,
    values: dict[str, str],
    scenario: str | None,
    run: tuple[str, ...] = ("--trajectory", "circle", "--duration", "3"),
) -> tuple[dict, np.ndarray]:
    tmp.mkdir(parents=True, exist_ok=True)
    csv = tmp / "run.csv"
    args = ["--csv", str(csv), *run]
    if scenario is not None:
        (tmp / "scenario.toml").write_text(scenario)
        args += ["--scenario", str(tmp / "scenario.toml")]
    r = run_sil_variant(tmp, values, args, timeout_s=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), np.genfromtxt(
        csv, delimiter=",", names=True, dtype=None, encoding=None
    )


def _legs(a: np.ndarray, name: str) -> np.ndarray:
    return np.column_stack([a[f"{name}{i}"] for i in range(1, 7)])


REFERENCE_MOTION_M = 5e-6  # config/rig.toml's supervisor.stale_reference_motion_m
PAYLOAD = '[[event]]\nat_s = 0.5\nkind = "payload"\nmass_kg = 2.0\noffset_m = [0.05, 0.0, 0.0]\n'


@pytest.mark.parametrize(
    "name,values,scenario,run,circle",
    [
        ("circle, LQR, observer", {}, None, ("--trajectory", "circle", "--duration", "4"), True),
        (
            "circle, LQR, no observer",
            {"disturbance_observer_omega_rad_s": "0.0"},
            None,
            ("--trajectory", "circle", "--duration", "4"),
            True,
        ),
        (
            "circle, PD",
            {},
            None,
            ("--trajectory", "circle", "--outer-loop", "pd", "--duration", "4"),
            True,
        ),
        (
            "circle, 50 Hz guest",
            dict(GUEST_RT_SLOW_PEER),
            None,
            ("--trajectory", "circle", "--duration", "4"),
            True,
        ),
        ("payload onset", {}, PAYLOAD, ("--trajectory", "circle", "--duration", "4"), False),
        (
            "payload onset, no observer",
            {"disturbance_observer_omega_rad_s": "0.0"},
            PAYLOAD,
            ("--trajectory", "circle", "--duration", "4"),
            False,
        ),
        ("step", {}, None, ("--trajectory", "step", "--duration", "2"), False),
    ],
)
def test_a_healthy_count_is_not_taken_for_a_frozen_one_twice_in_a_row(
    tmp_path, name, values, scenario, run, circle
):
    """docs/control.md "Doubted lengths": the derivation of stale_reference_motion_m. A healthy
    count changes by the reference's change plus its tracking error's, so it stands still under
    a reference moving more than 5 um only where the tracking error changes by as much in one
    cycle: never on the circle (at 500 and at the guest's 50 Hz), for one cycle at a payload's
    onset or in a reference step. Such a cycle runs the leg on its prediction once; the stale
    check needs 10 in a row, so none may follow another."""
    r, a = _sil(
        tmp_path, {"stale_reference_motion_m": repr(REFERENCE_MOTION_M), **values}, scenario, run
    )
    assert not r["reaction"], r
    L, R = _legs(a, "L"), _legs(a, "L_ref")
    running = a["state"] == "running"
    # The reference at SYNC k is the row before's (each row records the one for the next SYNC).
    k = np.array([j for j in range(3, len(a)) if running[j - 3 : j + 1].all()])
    d_ref = R[k - 1] - R[k - 2]
    d_count = L[k] - L[k - 1]
    flagged = (d_count == 0) & (np.abs(d_ref) > REFERENCE_MOTION_M)
    in_a_row = flagged[1:] & flagged[:-1] & (np.diff(k) == 1)[:, None]
    print(
        f"{name}: tracking error's largest change per cycle "
        f"{np.abs(d_ref - d_count).max() * 1e6:.2f} um; counts standing still under a reference "
        f"moving > 5 um: {int(flagged.sum())} leg-cycles"
    )
    assert not in_a_row.any()
    if circle:
        assert not flagged.any()


@pytest.mark.parametrize("node", [2, 3])
@pytest.mark.parametrize("observer", ["40.0", "0.0"])
def test_a_frozen_count_at_speed_runs_the_leg_as_a_lost_tpdo_does(tmp_path, node, observer):
    """Node 2's reference moves 47 um per cycle at the freeze, node 3's 26.6 um: both above
    stale_reference_motion_m (5 um), so the leg runs on its prediction from the first frozen
    cycle to the reaction, as a leg whose TPDO is lost does. The bound is equality: up to the
    reaction the run is, bit for bit, the one in which the same leg's TPDO is lost at the same
    moment instead (missing_tpdo_cycles raised so that the loss causes no reaction), with and
    without the disturbance observer. (With the reference witness at stale_motion_m, 30 um,
    node 3's frozen count was fed to the law for 16 cycles and the stop moved the platform
    0.94 mm with the observer; now 0.11 mm, as after a lost TPDO.)"""
    values = {
        "stale_reference_motion_m": "5.0e-6",  # config/rig.toml's, stated for the test
        "disturbance_observer_omega_rad_s": observer,
    }
    frozen, f = _sil(
        tmp_path / "frozen",
        values,
        f'[[event]]\nat_s = {AT_S}\nkind = "freeze_encoder"\nnode = {node}\n',
    )
    lost, d = _sil(
        tmp_path / "lost",
        {**values, "missing_tpdo_cycles": "100000"},
        # The first frozen SYNC still reports the count sampled then: the count stands still
        # from the SYNC after, where the lost run's first TPDO is missing.
        f'[[event]]\nat_s = {AT_S + 0.002}\nkind = "drop_tpdo"\nnode = {node}\n',
    )
    assert frozen["reaction"] and frozen["cause"] == "stale position", frozen
    start = frozen["run_start_cycle"] + round(AT_S * frozen["rate_hz"])
    latch = frozen["latched_cycle"]
    assert latch - start >= 5, (start, latch)  # enough frozen cycles to see a push
    rows = np.searchsorted(f["cycle"], np.arange(1, latch))
    assert np.array_equal(f["cycle"][rows], d["cycle"][rows])
    L_f, L_d = _legs(f, "L")[rows], _legs(d, "L")[rows]
    F_f, F_d = _legs(f, "f_cmd")[rows], _legs(d, "f_cmd")[rows]
    # The frozen leg's column: the frozen run records its count, the lost one its prediction.
    others = [j for j in range(6) if j != node - 1]
    print(
        f"node {node}, observer {observer}: latched at {latch} ({latch - start} cycles after the "
        f"freeze); stop {frozen['stop_move_m'] * 1e6:.1f} um, {frozen['stop_turn_rad'] * 1e3:.3f}"
        f" mrad; largest force difference before it {np.abs(F_f - F_d).max():.3g} N"
    )
    assert np.array_equal(L_f[:, others], L_d[:, others])
    assert np.array_equal(F_f, F_d)
    assert frozen["saturated_cycles"] == 0, frozen


@pytest.mark.parametrize("rate", ["500", "50"])
def test_a_corrupted_length_is_not_acted_on(tmp_path, rate):
    """Node 6's 0x6064 off by 0x10000 counts (6.55 mm) for two SYNCs (scenario encoder_jump):
    the first is implausible, so the command in flight goes on; the second latches the
    reaction (implausible_position_cycles = 2), after which no force is commanded. So every
    command of the run is one the fault-free run also sent: its peak force is at most theirs
    and no limit is reached. Fed the clamped length instead, the law commanded the force limit
    for one period (1500 N) and the stop moved the platform 16 mm at 50 Hz (0.69 mm now) and
    0.35 mm of a leg at 500 Hz (0.10 mm now). 50 Hz: the fault catalog's rig
    (stewart_hil.rig.GUEST_RT_SLOW_PEER)."""
    values = {} if rate == "500" else dict(GUEST_RT_SLOW_PEER)
    period_s = 1.0 / float(rate)
    healthy, _ = _sil(tmp_path / "healthy", values, None)
    jump, _ = _sil(
        tmp_path / "jump",
        values,
        f'[[event]]\nat_s = {AT_S}\nkind = "encoder_jump"\nnode = 6\n'
        f"jump_m = {0x10000 * COUNT_M}\nduration_s = {1.5 * period_s}\n",
    )
    print(
        f"{rate} Hz: peak {jump['peak_force_N']} N (fault-free {healthy['peak_force_N']} N), "
        f"stop {jump['stop_move_m'] * 1e6:.1f} um, {jump['stop_turn_rad'] * 1e3:.3f} mrad, "
        f"largest leg excursion {jump['stop_excursion_max_m'] * 1e6:.1f} um"
    )
    assert jump["reaction"] and jump["cause"] == "implausible position", jump
    assert jump["peak_force_N"] <= healthy["peak_force_N"]
    assert jump["saturated_cycles"] == 0, jump
