"""The disturbance observer in the SIL (docs/control.md "Disturbance observer"): with a payload of
+-2 kg and every inertia +-10 % in the plant only, the circle tracks within 20 um rms and the
error at rest converges to within one encoder count, with no supervisor reaction; without the
observer the same runs miss both by far (the test can fail); and the frozen encoder of
config/scenarios/faults.toml is still caught as a stale position with the observer on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stewart_hil.experiments.sweep import write_true_model
from stewart_hil.paths import CONFIG_DIR, run_sil_variant

COUNT_M = 1e-7  # drive.encoder_resolution_m of config/rig.toml
CIRCLE_RMS_M = 20e-6  # the circle's goal under the model mismatch (docs/control.md)
OMEGA_D = "40.0"  # config/rig.toml's disturbance observer pole [rad/s]


def _sil(tmp: Path, omega_d: str, payload: float, inertia: float, *args: str) -> tuple[dict, Path]:
    tmp.mkdir(parents=True, exist_ok=True)
    write_true_model(tmp, payload, inertia)
    values = {"disturbance_observer_omega_rad_s": omega_d, "true": '"true.toml"'}
    csv = tmp / "run.csv"
    r = run_sil_variant(tmp, values, ["--csv", str(csv), *args], timeout_s=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), csv


def _rest_error_counts(csv: Path, after_s: float) -> np.ndarray:
    """Per leg, the mean of L_ref(k-1) - L(k) over running cycles after `after_s` [counts]."""
    a = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding=None)
    L = np.column_stack([a[f"L{i}"] for i in range(1, 7)])
    R = np.column_stack([a[f"L_ref{i}"] for i in range(1, 7)])
    ok = [
        k
        for k in range(1, len(a))
        if a["state"][k] == "running" and a["state"][k - 1] == "running" and a["t_s"][k] > after_s
    ]
    assert len(ok) > 100
    return np.array([R[k - 1] - L[k] for k in ok]).mean(axis=0) / COUNT_M


@pytest.mark.parametrize("payload,inertia", [(2.0, 1.1), (-2.0, 0.9)])
def test_the_observer_removes_a_payload_and_inertia_error(tmp_path, payload, inertia):
    circle = ["--trajectory", "circle", "--duration", "4"]
    hold = ["--trajectory", "hold", "--duration", "4"]
    on, _ = _sil(tmp_path / "c_on", OMEGA_D, payload, inertia, *circle)
    assert not on["reaction"] and on["state"] == "stopped", on
    assert on["rms_error_m"] <= CIRCLE_RMS_M, on
    rest_on, csv = _sil(tmp_path / "h_on", OMEGA_D, payload, inertia, *hold)
    assert not rest_on["reaction"], rest_on
    # After 3.5 s: 140 time constants of the slowest pole exp(-40 T) have passed.
    rest = np.abs(_rest_error_counts(csv, 3.5)).max()
    print(
        f"payload {payload:+} kg, inertia x{inertia}: circle rms {on['rms_error_m'] * 1e6:.2f} um"
    )
    print(f"  mean rest error, worst leg: {rest:.2f} counts with the observer")
    assert rest <= 1.0
    # Without the observer: the payload's sag stays (hundreds of um), so both bounds fail.
    off, _ = _sil(tmp_path / "c_off", "0.0", payload, inertia, *circle)
    assert off["rms_error_m"] > 10 * CIRCLE_RMS_M, off
    _, csv_off = _sil(tmp_path / "h_off", "0.0", payload, inertia, *hold)
    rest_off = np.abs(_rest_error_counts(csv_off, 3.5)).max()
    print(f"  without: circle rms {off['rms_error_m'] * 1e6:.2f} um, rest {rest_off:.0f} counts")
    assert rest_off > 100.0


def test_the_frozen_encoder_is_still_caught_with_the_observer_on(tmp_path):
    r, _ = _sil(
        tmp_path,
        OMEGA_D,
        0.0,
        1.0,
        "--scenario",
        str(CONFIG_DIR / "scenarios" / "faults.toml"),
        "--trajectory",
        "circle",
        "--duration",
        "4",
    )
    assert r["reaction"] and r["cause"] == "stale position", r
    # faults.toml freezes node 2 at 1.0 s; the stale check needs 10 cycles (20 ms) of it.
    assert r["latched_cycle"] - r["run_start_cycle"] <= (1.0 + 0.1) * 500


def test_a_frozen_encoder_at_speed_is_caught_as_early_with_the_observer_as_without(tmp_path):
    """Node 3 frozen at 1.7 s (cycle 855), the circle at full speed. The observer takes a frozen
    count up as a disturbance within a few periods, so its prediction soon moves less than
    stale_motion_m (30 um) per cycle; the reference does not, and is the stale check's second
    witness: node 3's reference moves 26.6 um per cycle at the freeze (`stewart-sil --csv`,
    L_ref3), above stale_reference_motion_m (5 um), so the reference alone latches at 864 with
    or without the observer, and the prediction can only start the run of stale cycles earlier.
    So with the observer the reaction latches at most one cycle after the run without it. (With
    the prediction as the only witness it latched at 889, after 4.3 mm instead of 0.11 mm.)"""
    scenario = tmp_path / "freeze.toml"
    scenario.write_text(
        '[[event]]\nat_s = 1.7\nkind = "freeze_encoder"\nnode = 3\nduration_s = 1.0\n'
    )
    args = ["--scenario", str(scenario), "--trajectory", "circle", "--duration", "3"]
    on, _ = _sil(tmp_path / "on", OMEGA_D, 0.0, 1.0, *args)
    off, _ = _sil(tmp_path / "off", "0.0", 0.0, 1.0, *args)
    for r in (on, off):
        assert r["reaction"] and r["cause"] == "stale position", r
    assert off["latched_cycle"] <= on["latched_cycle"] <= off["latched_cycle"] + 1, (on, off)
