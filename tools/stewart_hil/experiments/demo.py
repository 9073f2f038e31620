"""`stewart-hil demo`: the rig's main job, and `stewart-hil model-demo`, the model alone.

demo: the home-pose figures of the model, then the whole rig on vcan (lcm-logger,
stewart-can2lcm, stewart-plant, stewart-controller; in the test guest where this machine has
no vcan) tracking the circle with the chosen outer loop; prints the summary and writes the log,
CSV, plots and summary.md under results/demo/<time>/. model-demo: the open-loop instability
under constant holding forces and an energy-conserving run on leg springs (CSV files, a PNG).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from stewart_hil import model
from stewart_hil.paths import RESULTS_DIR, require

LEGS = range(1, 7)
# The demo's animation: the platform's first seconds of plant time (the ramp into the circle
# and most of a turn); rendering takes about 5 s per second shown on this machine.
DEMO_ANIMATION_S = 3.0


def _write_csv(path: Path, series: dict[str, np.ndarray]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(series.keys())
        w.writerows(zip(*(v.tolist() for v in series.values()), strict=True))


def _legs(series: dict[str, np.ndarray]) -> np.ndarray:
    return np.column_stack([series[f"L{i}"] for i in LEGS])


def _rig() -> dict:
    return json.loads(model.run_model(["rig"]))


def run_demo(
    out_dir: Path | None,
    outer_loop: str | None = None,
    clock: str = "auto",
    animate: bool = True,
) -> int:
    """The rig end to end: home figures, then the circle on plant + controller over vcan;
    `outer_loop` None: the rig file's."""
    from stewart_hil.paths import rig_settings
    from stewart_hil.rig.run import RunOptions, run_rig

    outer_loop = outer_loop or rig_settings()["control"]["outer_loop"]

    out = out_dir or RESULTS_DIR / "demo" / time.strftime("%Y%m%d-%H%M%S")
    _home_figures()
    print(f"\nThe rig: circle of 10 mm radius, period 2 s, {outer_loop.upper()} outer loop, 4 s")
    return run_rig(
        RunOptions(
            trajectory="circle",
            outer_loop=outer_loop,
            duration_s=4.0,
            clock=clock,
            out=out,
            animate_s=DEMO_ANIMATION_S if animate else None,
        )
    )


def _home_figures() -> None:
    p = model.params()
    home = p["home"]
    ik = model.ik(home)
    f_hold = model.statics(home)["f"]
    weight = (p["m_p"] + 6 * (p["m_d"] + p["m_u"])) * p["g"]
    print("Home pose p = [" + " ".join(f"{v:.3f}" for v in home[:3]) + "] m, no rotation")
    print("  leg lengths L [m]:        " + " ".join(f"{v:8.4f}" for v in ik["L"]))
    print("  holding forces f [N]:     " + " ".join(f"{v:8.1f}" for v in f_hold))
    print(f"  cond(H):                  {ik['cond_H']:.1f}")
    print(f"  weight of platform+legs:  {weight:.1f} N; sum of |f|: {np.abs(f_hold).sum():.0f} N")


def run_model_demo(out_dir: Path | None = None) -> Path:
    """The model alone: prints its figures and returns the directory it wrote."""
    out = out_dir or RESULTS_DIR / "model-demo" / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    p = model.params()
    rig = _rig()
    home = p["home"]
    ik = model.ik(home)
    f_hold = model.statics(home)["f"]
    weight = (p["m_p"] + 6 * (p["m_d"] + p["m_u"])) * p["g"]
    lo = np.array(rig["legs"]["min_length_m"])
    hi = np.array(rig["legs"]["max_length_m"])

    print("Home pose p = [" + " ".join(f"{v:.3f}" for v in home[:3]) + "] m, no rotation")
    print("  leg lengths L [m]:        " + " ".join(f"{v:8.4f}" for v in ik["L"]))
    print("  holding forces f [N]:     " + " ".join(f"{v:8.1f}" for v in f_hold))
    print(f"  cond(H):                  {ik['cond_H']:.1f}")
    print(f"  weight of platform+legs:  {weight:.1f} N; sum of |f|: {np.abs(f_hold).sum():.0f} N")

    # 1. Open loop: the holding forces and a tiny push. The equilibrium is unstable.
    push = [0.0, 0.0, 1e-3, 0.0, 0.0, 0.0]
    a = model.simulate(home, push, f_hold, duration_s=1.1, dt_s=1e-4)
    dev = np.sqrt(sum((a[k] - h) ** 2 for k, h in zip(("x", "y", "z"), home[:3], strict=True)))
    L_a = _legs(a)
    outside = np.any((L_a < lo) | (L_a > hi), axis=1)
    t_out = float(a["t"][np.argmax(outside)]) if outside.any() else None
    _write_csv(out / "open_loop.csv", a)
    print("\nOpen loop, constant holding forces, push of 1 mm/s along z (RK4, dt 0.1 ms):")
    for t in (0.1, 0.25, 0.5, 0.75, 1.0):
        i = int(np.argmin(np.abs(a["t"] - t)))
        print(f"  t = {t:.2f} s: position deviation {dev[i] * 1e3:10.4f} mm")
    print(
        "  leaves the stroke at t = "
        + (f"{t_out:.3f} s" if t_out is not None else "(not within 1.1 s)")
    )

    # 2. Gravity off, each leg a 2e4 N/m spring, a small twist: without friction the energy is
    # conserved; with the paper's friction it decays.
    twist = [0.01, -0.005, 0.008, 0.02, -0.01, 0.015]
    springs = {"stiffness_n_per_m": 2e4, "gravity_m_s2": 0.0}
    b = model.simulate(home, twist, [0.0] * 6, 1.0, 1e-4, frictionless=True, **springs)
    c = model.simulate(home, twist, [0.0] * 6, 1.0, 1e-4, **springs)
    L_b = _legs(b)
    spring = 0.5 * 2e4 * ((L_b - L_b[0]) ** 2).sum(axis=1)
    energy = b["kinetic"] + spring
    drift = float(np.max(np.abs(energy - energy[0])) / energy[0])
    L_c = _legs(c)
    energy_c = c["kinetic"] + 0.5 * 2e4 * ((L_c - L_c[0]) ** 2).sum(axis=1)
    _write_csv(out / "springs.csv", b)
    _write_csv(out / "springs_friction.csv", c)
    print("\nLeg springs 2e4 N/m, gravity off, 1 s (RK4, dt 0.1 ms):")
    print(f"  initial kinetic energy {energy[0] * 1e3:.4f} mJ")
    print(f"  frictionless: max relative energy drift {drift:.2e}")
    print(f"  with friction: {100 * (1 - energy_c[-1] / energy_c[0]):.1f} % dissipated in 1 s")

    _plot(out / "demo.png", a, dev, t_out, b, L_b, spring)
    print(f"\nwrote {out}/open_loop.csv, springs.csv, springs_friction.csv, demo.png")
    return out


def _plot(
    path: Path,
    a: dict,
    dev: np.ndarray,
    t_out: float | None,
    b: dict,
    L_b: np.ndarray,
    spring: np.ndarray,
) -> None:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    ax[0, 0].semilogy(a["t"][1:], dev[1:] * 1e3)
    if t_out is not None:
        ax[0, 0].axvline(t_out, color="r", ls="--", label="stroke limit reached")
        ax[0, 0].legend()
    ax[0, 0].set(xlabel="t [s]", ylabel="|p - p_home| [mm]", title="Open loop: holding forces")
    for i in LEGS:
        ax[0, 1].plot(a["t"], a[f"L{i}"], label=f"L{i}")
    ax[0, 1].set(xlabel="t [s]", ylabel="leg length [m]", title="Open loop: leg lengths")
    ax[0, 1].legend(ncol=3, fontsize=8)
    ax[1, 0].plot(b["t"], b["kinetic"] * 1e3, label="kinetic")
    ax[1, 0].plot(b["t"], spring * 1e3, label="springs")
    ax[1, 0].plot(b["t"], (b["kinetic"] + spring) * 1e3, "k", label="total")
    ax[1, 0].set(xlabel="t [s]", ylabel="energy [mJ]", title="Leg springs, gravity off")
    ax[1, 0].legend()
    for i in range(6):
        ax[1, 1].plot(b["t"], (L_b[:, i] - L_b[0, i]) * 1e3, label=f"L{i + 1}")
    ax[1, 1].set(xlabel="t [s]", ylabel="L - L(0) [mm]", title="Leg springs: leg motion")
    ax[1, 1].legend(ncol=3, fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)
