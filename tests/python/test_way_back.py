"""The way back from a stop that left a leg beyond its stroke limit (docs/reliability.md "The way
back"). The drives' software limits (0x607D) lie legs.drive_limit_margin_m outside the stroke
limits, toward the end stops; a stop that overshoots a stroke limit by less leaves drives that can
be enabled again, and the fault reset then moves the platform home at
controller.return_speed_m_per_s, the supervisor letting the leg outside move inwards only. In the
SIL (stewart-sil --fault-reset, lockstep, deterministic) on the default rig at 500 Hz: the
platform lowered and tilted until leg 3 is 0.5 mm inside its 0.36 m limit, then node 3's power
stage off for 0.2 s (STO): the leg falls for the brake's closing time and the stop ends beyond the
limit."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from stewart_hil.paths import CONFIG_DIR, run_sil_variant

RIG = tomllib.loads((CONFIG_DIR / "rig.toml").read_text())
MIN_M = RIG["legs"]["min_length_m"][2]  # leg 3's stroke limit
MARGIN_M = RIG["legs"]["drive_limit_margin_m"]
SPEED_M_S = RIG["controller"]["return_speed_m_per_s"]
TOL_M = RIG["supervisor"]["max_prediction_error_m"]  # how far out the way back may go
HOME = np.array([0.6123928, 0.4658594, 0.4207434, 0.7661756, 0.5371452, 0.4939889])
# The low pose: leg 3 at 0.36047 m (stewart-model ik), every static force under 940 N.
LOW = [-0.0164, -0.0164, 0.3745, -0.082, 0.0, 0.082]
STO_AT_S, RESET_AT_S = 2.5, 3.5
T_S = 1.0 / RIG["control"]["rate_hz"]


def _files(tmp: Path) -> tuple[Path, Path]:
    """Home to the low pose over 2 s (a quintic, sampled every 0.1 s), then held."""
    traj = tmp / "low.csv"
    rows = ["t,x,y,z,alpha,beta,gamma"]
    home = [0.0, 0.0, 0.395, 0.0, 0.0, 0.0]
    for k in range(21):
        x = k * 0.1 / 2.0
        s = x**3 * (10 - 15 * x + 6 * x * x)
        rows.append(
            ",".join(
                [f"{k * 0.1:.2f}"]
                + [f"{h + s * (p - h):.6f}" for h, p in zip(home, LOW, strict=True)]
            )
        )
    rows += [",".join([f"{t:.2f}"] + [f"{p:.6f}" for p in LOW]) for t in (3, 4, 6, 8, 10, 12, 16)]
    traj.write_text("\n".join(rows) + "\n")
    scen = tmp / "sto.toml"
    scen.write_text(f'[[event]]\nat_s = {STO_AT_S}\nkind = "sto"\nnode = 3\nduration_s = 0.2\n')
    return traj, scen


def _run(tmp: Path, values: dict[str, str], duration_s: float) -> tuple[dict, np.ndarray]:
    tmp.mkdir(parents=True, exist_ok=True)
    traj, scen = _files(tmp)
    csv = tmp / "run.csv"
    args = ["--trajectory", str(traj), "--scenario", str(scen), "--duration", str(duration_s)]
    args += ["--fault-reset", str(RESET_AT_S), "--csv", str(csv)]
    r = run_sil_variant(tmp, values, args, timeout_s=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), np.genfromtxt(
        csv, delimiter=",", names=True, dtype=None, encoding=None
    )


def _legs(a: np.ndarray) -> np.ndarray:
    return np.column_stack([a[f"L{i}"] for i in range(1, 7)])


def test_a_stop_beyond_a_stroke_limit_is_brought_back_home(tmp_path):
    js, a = _run(tmp_path, {}, 12.0)
    L = _legs(a)
    reset = js["resets"][0]
    k = int(np.searchsorted(a["cycle"], reset["cycle"]))
    L3 = L[k, 2]
    # The premise: the stop left leg 3 beyond its stroke limit, inside the drives' limit.
    assert [r["cause"] for r in js["reactions"]] == ["drive left operation enabled"], js
    assert MIN_M - MARGIN_M < L3 < MIN_M, L3
    # The reset takes the way back and says so; the move's time gives the largest leg motion a
    # quintic's peak speed of return_speed_m_per_s: 15/8 of the mean.
    assert reset["accepted"], reset
    m = re.fullmatch(
        r"fault reset: leg 3 ([\d.]+) mm outside its stroke limit; the way back home over "
        r"([\d.]+) s",
        reset["message"],
    )
    assert m, reset["message"]
    assert float(m[1]) == pytest.approx((MIN_M - L3) * 1e3, abs=0.05)
    move_s = 1.875 * np.abs(HOME - L[k]).max() / SPEED_M_S
    assert float(m[2]) == pytest.approx(move_s, abs=0.05)
    # No reaction after it; the run ends in its safe stop.
    assert len(js["reactions"]) == 1 and js["state"] == "stopped", js
    after = np.flatnonzero((a["cycle"] > reset["cycle"]) & (a["state"] == "running"))
    # Leg 3 never further out than at the reset (the supervisor's allowance is TOL_M outwards;
    # the enable at the holding forces gave it none).
    assert L[after, 2].min() >= L3 - TOL_M
    # Peak leg speed: return_speed_m_per_s, to within 5 %: 15/8 is exact for a straight line in
    # leg space; the legs' lengths along the straight line in pose space curve by second order in
    # the 6 cm and 0.08 rad of this move (measured: 0.5 % over).
    speed = np.abs(np.diff(L[after], axis=0)).max() / T_S
    print(f"leg 3 {L3:.5f} m at the reset; peak leg speed {speed:.4f} m/s; move {m[2]} s")
    assert speed <= 1.05 * SPEED_M_S, speed
    # Home at the end, every leg inside its limits: to within 10 encoder counts (1 um; the loop
    # holding a pose at rest settles within a few, measured 2).
    assert np.abs(L[after[-1]] - HOME).max() <= 1e-6, L[after[-1]] - HOME
    assert (L[after[-1]] >= MIN_M).all()


def test_without_the_margin_the_reset_is_refused_and_the_brakes_hold(tmp_path):
    # The drives' limits at the stroke limits (the margin 0): the drive would fault at once when
    # enabled beyond them, so the reset is refused, naming the leg and the limits.
    js, a = _run(tmp_path, {"drive_limit_margin_m": "0.0"}, 5.0)
    reset = js["resets"][0]
    assert not reset["accepted"], reset
    assert re.fullmatch(
        r"fault reset refused: leg 3 at 0\.35\d+ m is beyond the drives' limits \[0\.3600, "
        r"0\.8400\] m \(0x607D\): no way back under control, the brakes hold it",
        reset["message"],
    ), reset["message"]
    assert "running" not in set(a["state"][a["cycle"] > reset["cycle"]])


def test_a_fault_reset_before_the_one_given_before_it_is_refused(tmp_path):
    args = ["--duration", "0.1", "--fault-reset", "2", "--fault-reset", "1"]
    r = run_sil_variant(tmp_path, {}, args, timeout_s=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "--fault-reset 1.000000: before the --fault-reset given before it" in r.stderr, r.stderr
    assert r.stdout == ""
