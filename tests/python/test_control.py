"""The control core through stewart-loop and stewart-care: the Riccati solver against scipy, the
closed loop against its analytic and discrete-time models, the effect of a payload mismatch
against a bound derived from it, and the commanded-force noise against a bound derived from the
encoder quantum. Every bound is derived next to it (docs/control.md)."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import project_binary
from stewart_hil import model
from stewart_hil.experiments.loop_model import (
    Loop,
    homogeneous_response,
    l1_disturbance_gain,
    l1_second_order,
    step_metrics,
)
from stewart_hil.paths import CONFIG_DIR

LQR = (1264.911064, 71.1324267)  # K_P, K_D from Q = diag(160000, 253), R = 0.1 (asserted in C++)
PD = (1225.0, 70.0)
PD_PRINTED = (1225.0, 35.0)
# The loop model (tools/stewart_hil/loop_model.py) has no disturbance state: the comparisons
# with it run without the disturbance observer the rig file turns on.
NO_DOB = ["--disturbance-omega", "0"]
T_S = 0.002  # the rig's period [s]


# The law's errors are taken at the period's midpoint, implicit in w (ctc.cpp): a length error
# enters w with K_P / S, a velocity error with (K_D + K_P T/2) / S.
def law_gains(kp: float, kd: float, T: float = T_S) -> tuple[float, float]:
    s = 1.0 + kp * T * T / 8.0 + kd * T / 2.0
    return kp / s, (kd + kp * T / 2.0) / s


def sil(*args: str, csv_path: Path | None = None, config: Path | None = None) -> dict:
    cmd = [str(project_binary("stewart-loop")), *args]
    if config:
        cmd += ["--config", str(config)]
    if csv_path:
        cmd += ["--csv", str(csv_path)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    rows = list(csv.reader(path.open()))
    data = np.array(rows[1:], dtype=float)
    return {k: data[:, i] for i, k in enumerate(rows[0])}


def legs(d: dict, name: str) -> np.ndarray:
    return np.column_stack([d[f"{name}{i}"] for i in range(1, 7)])


@pytest.fixture()
def fast_rig(tmp_path: Path) -> Path:
    """The default rig with the force-rate limit lifted (for loop-shape tests only)."""
    shutil.copy(CONFIG_DIR / "paper.toml", tmp_path / "paper.toml")
    text = (CONFIG_DIR / "rig.toml").read_text()
    assert "max_force_rate_N_per_s = 2.0e5" in text
    (tmp_path / "rig.toml").write_text(text.replace("= 2.0e5", "= 1.0e9"))
    return tmp_path / "rig.toml"


@pytest.mark.parametrize("n, m", [(2, 1), (3, 1), (4, 2), (6, 3)])
def test_riccati_solver_matches_scipy_on_random_stabilizable_systems(n, m):
    from scipy.linalg import solve_continuous_are

    rng = np.random.default_rng(100 + n)
    exe = project_binary("stewart-care")
    for _ in range(20):
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, m))
        C = rng.normal(size=(n, n))
        Q = C.T @ C + 1e-3 * np.eye(n)
        Rh = rng.normal(size=(m, m))
        R = Rh @ Rh.T + 0.1 * np.eye(m)
        P_ref = solve_continuous_are(A, B, Q, R)
        stdin = " ".join(repr(float(v)) for M in (A, B, Q, R) for v in M.ravel())
        r = subprocess.run(
            [str(exe), str(n), str(m)], input=stdin, capture_output=True, text=True, timeout=30
        )
        assert r.returncode == 0, r.stdout + r.stderr
        P = np.array(json.loads(r.stdout)["P"])
        np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-9 * np.abs(P_ref).max())


def test_exact_model_short_period_follows_the_characteristic_equation(tmp_path, fast_rig):
    # Exact model, ideal wire, 5 kHz: after a 0.1 mm step of the reference every leg error obeys
    # e'' + K_D e' + K_P e = 0 with e'(0) = 0. The force is held over each period (zero-order
    # hold), which acts as a delay of T/2: the response differs from the continuous one by about
    # (T/2) max|h'| e(0). Bound: twice that, for the second-order terms.
    T = 1 / 5000
    out = tmp_path / "step.csv"
    sil(
        "--rate",
        "5000",
        "--trajectory",
        "step",
        "--step-z",
        "1e-4",
        "--step-at",
        "0.1",
        "--ideal-wire",
        "--duration",
        "0.5",
        *NO_DOB,
        csv_path=out,
        config=fast_rig,
    )
    d = read_csv(out)
    k0 = int(np.argmin(np.abs(d["t"] - 0.1)))
    t = d["t"][k0:] - 0.1
    e = legs(d, "e")[k0:]
    h = homogeneous_response(*LQR, t)
    dh = np.gradient(homogeneous_response(*LQR, np.linspace(0, 0.5, 50001)), 1e-5)
    bound = 2 * (T / 2) * np.max(np.abs(dh))
    for i in range(6):
        assert abs(e[0, i]) > 3e-5  # the step reached every leg
        dev = np.max(np.abs(e[:, i] / e[0, i] - h))
        assert dev <= bound, (i, dev, bound)


@pytest.mark.parametrize(
    "name, gains, args",
    [
        # Without the disturbance observer: the loop model has no disturbance state (with it the
        # step force's offset is cancelled, tests/python/test_disturbance.py).
        ("lqr", LQR, ["--outer-loop", "lqr", *NO_DOB]),
        ("pd", PD, ["--outer-loop", "pd", *NO_DOB]),
        ("pd-printed", PD_PRINTED, ["--outer-loop", "pd", "--xi", "0.5", *NO_DOB]),
    ],
)
def test_force_step_matches_the_discrete_time_loop_model(tmp_path, name, gains, args):
    # 5 N along z from t = 0.5 s while holding home, ideal wire. Each leg's error is d_i g(t)
    # with g the response of Loop (one-period delay, observer, prediction) to a unit
    # acceleration disturbance, so z(t) - z(0) is proportional to g(t) and has its overshoot
    # and settling time. The SIL differs from the linear model only by the kinematic
    # nonlinearity over a 0.17 mm excursion, relative size ~ 0.17e-3 / 0.42 m = 4e-4: the band
    # is +-2e-3 in overshoot (5x that) and +-2 periods in settling time (the grid quantum T
    # twice: the 2 % crossing can move by one sample on each side).
    out = tmp_path / f"{name}.csv"
    sil(
        "--trajectory",
        "hold",
        "--force-step-z",
        "5",
        "--force-step-at",
        "0.5",
        "--ideal-wire",
        "--duration",
        "2.0",
        *args,
        csv_path=out,
    )
    d = read_csv(out)
    sil_m = step_metrics(d["t"], d["z"] - d["z"][0], 0.5)
    T = 0.002
    g = Loop(*gains, T, 200.0).disturbance_response(int(1.5 / T) + 1)
    model_m = step_metrics(np.arange(len(g)) * T, g, 0.0)
    assert sil_m["final"] > 0  # the platform is pushed up and held there
    assert model_m["overshoot"] - 2e-3 <= sil_m["overshoot"] <= model_m["overshoot"] + 2e-3
    assert model_m["settling_s"] - 2 * T <= sil_m["settling_s"] <= model_m["settling_s"] + 2 * T
    (tmp_path / f"{name}.json").write_text(json.dumps({"sil": sil_m, "model": model_m}))


def test_lqr_overshoots_less_than_pd_at_the_printed_gains():
    T = 0.002
    o = {}
    for name, gains in (("lqr", LQR), ("pd-printed", PD_PRINTED)):
        g = Loop(*gains, T, 200.0).disturbance_response(750)
        o[name] = step_metrics(np.arange(750) * T, g, 0.0)["overshoot"]
    assert o["lqr"] < o["pd-printed"]
    assert o["pd-printed"] > 0.1  # zeta = 0.5: a real overshoot


def test_payload_mismatch_error_is_larger_and_within_the_derived_bound(tmp_path):
    # With true A, B and nominal A_hat, B_hat the plant's leg accelerations are
    #   Lddot = A^-1 (A_hat w + B_hat - B) = w + eta,  eta = A^-1 ((A_hat - A) w + (B_hat - B)),
    # w = Lddot_d + K_P e + K_D e_dot the law's demand: the mismatch is a disturbance eta on the
    # loop. By superposition |e_i| <= |e_exact,i| + G max|eta_i|, G the l1 gain of the loop from
    # an acceleration disturbance to the error (Loop: one-period delay, observer, prediction;
    # its continuous counterpart 1/(s^2 + K_D s + K_P) would give 1/K_P, too small, because the
    # observer attributes an unmodelled acceleration partly to velocity). eta is evaluated on
    # every 20th cycle with both models at the run's own state and demand.
    exact = tmp_path / "exact.csv"
    heavy = tmp_path / "heavy.csv"
    base = ["--trajectory", "circle", "--circle-radius", "0.01", "--duration", "4", *NO_DOB]
    e0 = sil(*base, csv_path=exact)
    e1 = sil(*base, "--payload-kg", "4", csv_path=heavy)
    assert e1["max_error_m"] > e0["max_error_m"]
    assert e1["rms_error_m"] > e0["rms_error_m"]
    # The plant's parameter file: 10 % more platform mass, inertia scaled with it (as the SIL).
    text = (CONFIG_DIR / "paper.toml").read_text()
    p = model.params()
    I_scaled = p["I_p"] * 44.0 / 40.0
    true_file = tmp_path / "true.toml"
    rows = ",\n".join("  [" + ", ".join(repr(float(v)) for v in row) + "]" for row in I_scaled)
    start = text.index("inertia_kg_m2 = [")
    end = text.index("\n]\n", start) + 3
    true_file.write_text(
        text[:start].replace("mass_kg = 40.0", "mass_kg = 44.0")
        + f"inertia_kg_m2 = [\n{rows},\n]\n"
        + text[end:]
    )
    d = read_csv(heavy)
    L_ref = legs(d, "L_ref")
    T = 0.002
    Lddot_d = np.gradient(np.gradient(L_ref, T, axis=0), T, axis=0)
    e = legs(d, "e")
    w = Lddot_d + LQR[0] * e + LQR[1] * np.gradient(e, T, axis=0)
    eta_max = np.zeros(6)
    for k in range(0, len(d["t"]), 20):
        pose = [d[c][k] for c in ("x", "y", "z", "alpha", "beta", "gamma")]
        H = np.array(model.ik(pose)["H"])
        twist = np.linalg.solve(H.T, legs(d, "Ldot")[k])
        nom = model.dynamics(pose, twist)
        tru = model.dynamics(pose, twist, params_file=true_file)
        eta = np.linalg.solve(tru["A"], (nom["A"] - tru["A"]) @ w[k] + nom["B"] - tru["B"])
        eta_max = np.maximum(eta_max, np.abs(eta))
    G = l1_disturbance_gain(Loop(*LQR, T, 200.0))
    assert G > l1_second_order(*LQR)  # the observer makes the loop softer than 1/K_P
    bound = np.abs(legs(read_csv(exact), "e")).max(axis=0) + G * eta_max
    err = np.abs(legs(d, "e")).max(axis=0)
    print(
        f"payload mismatch: max leg error {err.max() * 1e6:.1f} um, "
        f"bound {bound.max() * 1e6:.1f} um, exact model {e0['max_error_m'] * 1e6:.1f} um, "
        f"G = {G:.3e} s^2"
    )
    assert np.all(err <= bound), (err, bound)
    assert np.any(err > 0.3 * bound)  # the bound is not vacuous


def test_commanded_force_noise_from_the_encoder_is_within_its_quantization_bound(tmp_path):
    # Noise on the command caused by the 0.1 um encoder alone: the same run with the encoder
    # quantised and ideal (forces unquantised in both). Bound: a measurement error |nu| <= q/2
    # reaches the predicted length and velocity through the observer with l1 gains G_L, G_V
    # (sum of |impulse response| of the observer error system), and the force through
    # |A_hat|_row (K_P' G_L + K_D' G_V) q/2, A_hat's largest absolute row sum on the circle,
    # K_P', K_D' the law's gains on the predicted length and velocity (law_gains).
    q = 1e-7
    runs = {}
    for name, extra in (("quantised", NO_DOB), ("ideal", ["--ideal-encoder", *NO_DOB])):
        path = tmp_path / f"{name}.csv"
        sil(
            "--trajectory",
            "circle",
            "--circle-radius",
            "0.01",
            "--duration",
            "3",
            "--ideal-force",
            *extra,
            csv_path=path,
        )
        runs[name] = read_csv(path)
    noise = legs(runs["quantised"], "f_cmd") - legs(runs["ideal"], "f_cmd")
    T = 0.002
    k1, k2 = Loop(*LQR, T, 200.0).observer_gains()
    Phi = np.array([[1, T], [0, 1]])
    K = np.array([k1, k2])
    E = (np.eye(2) - np.outer(K, [1, 0])) @ Phi
    x = K.copy()  # impulse response of the corrected estimate to a unit measurement error
    gl = gv = 0.0
    for _ in range(2000):
        p = Phi @ x  # the prediction the law uses
        gl, gv = gl + abs(p[0]), gv + abs(p[1])
        x = E @ x
    kp, kd = law_gains(*LQR)
    d = runs["ideal"]
    A_row = 0.0
    for k in range(0, len(d["t"]), 100):
        pose = [d[c][k] for c in ("x", "y", "z", "alpha", "beta", "gamma")]
        A = model.dynamics(pose, [0.0] * 6)["A"]
        A_row = max(A_row, float(np.abs(A).sum(axis=1).max()))
    bound = A_row * (kp * gl + kd * gv) * q / 2
    assert np.abs(noise).max() <= bound, (np.abs(noise).max(), bound)
    assert np.abs(noise).max() > 0.0  # quantization really reached the command
    # At rest the counts do not change: no encoder noise on the command at all.
    rest = {}
    for name, extra in (("quantised", NO_DOB), ("ideal", ["--ideal-encoder", *NO_DOB])):
        path = tmp_path / f"rest-{name}.csv"
        sil("--trajectory", "hold", "--duration", "1", "--ideal-force", *extra, csv_path=path)
        rest[name] = legs(read_csv(path), "f_cmd")
    rest_noise = rest["quantised"][250:] - rest["quantised"][250:].mean(axis=0)
    assert np.abs(rest_noise).max() <= bound
    print(
        f"force noise from the encoder: tracking max {np.abs(noise).max():.3f} N "
        f"(std {noise.std():.3f} N), at rest max {np.abs(rest_noise).max():.3f} N; "
        f"bound {bound:.3f} N"
    )
    assert math.isfinite(bound)
