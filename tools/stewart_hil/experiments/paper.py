"""`stewart-hil paper`: the three experiments of the seed paper (docs/control.md) into
results/paper/, with the two caveats shown: (a) the 1 N pulse runs open loop on the dynamics
(no wire), reported as the deviation from the unperturbed equilibrium until a stroke limit,
with the linearised eigenvalues and a gravity-off variant; (b, c) the circle and the 5 N z-step
run in the SIL with LQR, PD at the seed's printed gains (K_D = 35) and PD corrected (K_D = 70).
Every number in the summary comes out of this command."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np

from stewart_hil import model
from stewart_hil.experiments.loop_model import Loop, step_metrics
from stewart_hil.paths import RESULTS_DIR, binary, require

# The paper's controllers without the disturbance observer (as the paper has them), and LQR with
# it at the rig's default pole (config/rig.toml).
NO_DOB = ["--disturbance-omega", "0"]
CONTROLLERS = {
    "LQR (Q = diag(160000, 253), R = 0.1)": ["--outer-loop", "lqr", *NO_DOB],
    "PD printed (w = 35, xi = 0.5: K_D = 35)": ["--outer-loop", "pd", "--xi", "0.5", *NO_DOB],
    "PD corrected (w = 35, xi = 1: K_D = 70)": ["--outer-loop", "pd", "--xi", "1", *NO_DOB],
}
DOB_NAME = "LQR + disturbance observer (rig default)"
DOB = ["--outer-loop", "lqr"]
PAYLOAD = ["--payload-kg", "2"]  # at the platform COG, in the plant only
CIRCLE = [
    "--trajectory",
    "circle",
    "--circle-radius",
    "0.01",
    "--circle-period",
    "2",
    "--circle-ramp",
    "1",
    "--duration",
    "5",
]
STEP = ["--trajectory", "hold", "--force-step-z", "5", "--force-step-at", "0.5", "--duration", "2"]


def _sil(args: list[str], csv_path: Path) -> dict:
    r = subprocess.run(
        [str(binary("stewart-loop")), *args, "--csv", str(csv_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode != 0:
        raise RuntimeError(f"stewart-loop {' '.join(args)}: {r.stderr.strip()}")
    return json.loads(r.stdout)


def _read(path: Path) -> dict[str, np.ndarray]:
    header = path.open().readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {k: data[:, i] for i, k in enumerate(header)}


def _legs(d: dict, name: str) -> np.ndarray:
    return np.column_stack([d[f"{name}{i}"] for i in range(1, 7)])


def _pulse(out: Path, lo: np.ndarray, hi: np.ndarray, gravity: float | None) -> dict:
    home = model.params()["home"]
    f0 = model.statics(home)["f"] if gravity is None else np.zeros(6)
    g = {} if gravity is None else {"gravity_m_s2": gravity}
    base = model.simulate(home, [0.0] * 6, f0, 1.4, 1e-4, **g)
    a = model.simulate(home, [0.0] * 6, f0 + 1.0, 0.5, 1e-4, **g)
    last = {k: v[-1] for k, v in a.items()}
    pose = [last[k] for k in ("x", "y", "z", "alpha", "beta", "gamma")]
    twist = [last[k] for k in ("vx", "vy", "vz", "wx", "wy", "wz")]
    b = model.simulate(pose, twist, f0, 0.9, 1e-4, **g)
    t = np.concatenate([a["t"], 0.5 + b["t"][1:]])
    L = np.vstack([_legs(a, "L"), _legs(b, "L")[1:]])
    Ld = np.vstack([_legs(a, "Ldot"), _legs(b, "Ldot")[1:]])
    L_base = _legs(base, "L")[: len(t)]
    out_of_stroke = np.any((L < lo) | (L > hi), axis=1)
    n = int(np.argmax(out_of_stroke)) if out_of_stroke.any() else len(t)
    dev = L[:n] - L_base[:n]
    np.savetxt(
        out,
        np.column_stack([t[:n], dev, Ld[:n]]),
        delimiter=",",
        comments="",
        header="t,"
        + ",".join(f"dL{i}" for i in range(1, 7))
        + ","
        + ",".join(f"Ldot{i}" for i in range(1, 7)),
    )
    return {
        "t": t[:n],
        "dev": dev,
        "Ldot": Ld[:n],
        "t_stroke": float(t[n]) if n < len(t) else None,
        "base_drift_m": float(np.abs(L_base - L_base[0]).max()),
    }


def run_paper(out_dir: Path | None = None) -> Path:
    """Runs the experiments; writes CSV, PNG and summary.md; returns the directory."""
    t_start = time.monotonic()
    out = out_dir or RESULTS_DIR / "paper"
    out.mkdir(parents=True, exist_ok=True)
    rig = json.loads(model.run_model(["rig"]))
    lo = np.array(rig["legs"]["min_length_m"])
    hi = np.array(rig["legs"]["max_length_m"])
    home = model.params()["home"]
    f_hold = model.statics(home)["f"]
    lin = model.query(
        [
            "linearize",
            "--pose",
            *map(repr, map(float, home)),
            "--forces",
            *map(repr, map(float, f_hold)),
        ]
    )
    eig = sorted(zip(lin["eigenvalues_real"], lin["eigenvalues_imag"], strict=True), reverse=True)
    lines = [
        "# Seed experiments, regenerated",
        "",
        f"Command: `./hil paper` ({time.strftime('%Y-%m-%d')}). Rig: `config/rig.toml` "
        f"({rig['control']['rate_hz']:.0f} Hz, 0.1 um encoders, forces in 0.5 N steps); "
        "nominal model = true model unless stated.",
        "",
    ]

    # (a) the open-loop pulse
    pulse = _pulse(out / "pulse.csv", lo, hi, None)
    pulse0 = _pulse(out / "pulse_gravity_off.csv", lo, hi, 0.0)
    unstable = [e for e in eig if e[0] > 1e-9]
    lines += [
        "## (a) 1 N pulse on every leg for 0.5 s, open loop",
        "",
        "Linearised open-loop eigenvalues at home under the holding forces [1/s]: "
        + ", ".join(
            f"{r:.3f}{'+' if i >= 0 else '-'}{abs(i):.3f}j" if abs(i) > 1e-9 else f"{r:.3f}"
            for r, i in eig
        )
        + ".",
        f"{len(unstable)} are unstable (largest {eig[0][0]:.2f} 1/s: the equilibrium "
        "diverges with a time constant of " + f"{1 / eig[0][0]:.3f} s).",
        "",
        "| variant | stroke limit reached at | max deviation before [mm] |",
        "|---|---:|---:|",
    ]
    for name, p in (
        ("gravity on, holding forces", pulse),
        ("gravity off, no holding force", pulse0),
    ):
        ts = f"{p['t_stroke']:.3f} s" if p["t_stroke"] is not None else "not within 1.4 s"
        lines.append(f"| {name} | {ts} | {np.abs(p['dev']).max() * 1e3:.2f} |")
    lines += [
        "",
        f"The unperturbed run (holding forces, no pulse) drifts by "
        f"{pulse['base_drift_m']:.2e} m over 1.4 s: round-off growing at the unstable "
        "eigenvalues; the deviations above are taken against it.",
        "",
    ]

    # (b) the circle, (c) the 5 N z-step
    rows_b, rows_c, circles, steps = [], [], {}, {}
    dob_omega = rig["control"]["disturbance_observer_omega_rad_s"]
    for name, args in {**CONTROLLERS, DOB_NAME: DOB}.items():
        tag = args[1] + (args[3].replace(".", "") if "--xi" in args else "")
        tag += "_dob" if args is DOB else ""
        s = _sil(CIRCLE + args, out / f"circle_{tag}.csv")
        circles[name] = _read(out / f"circle_{tag}.csv")
        e = _legs(circles[name], "e")
        rows_b.append(
            f"| {name} | {s['kp']:.2f} | {s['kd']:.2f} | {np.sqrt(np.mean(e**2)) * 1e6:.2f} "
            f"| {np.abs(e).max() * 1e6:.2f} | {s['peak_force_N']:.1f} |"
        )
        _sil(STEP + args, out / f"step_{tag}.csv")
        d = steps[name] = _read(out / f"step_{tag}.csv")
        m = step_metrics(d["t"], d["z"] - d["z"][0], 0.5)
        g = Loop(
            s["kp"], s["kd"], 1 / rig["control"]["rate_hz"], rig["control"]["observer_omega_rad_s"]
        )
        if args is DOB:  # the loop model has no disturbance state
            rows_c.append(f"| {name} | {m['final'] * 1e6:.1f} | | | | |")
            continue
        resp = g.disturbance_response(751)
        mm = step_metrics(np.arange(751) / rig["control"]["rate_hz"], resp, 0.0)
        rows_c.append(
            f"| {name} | {m['final'] * 1e6:.1f} | {100 * m['overshoot']:.1f} | "
            f"{m['settling_s']:.3f} | {100 * mm['overshoot']:.1f} | {mm['settling_s']:.3f} |"
        )
    # (d) a payload the nominal model does not know: LQR with and without the observer.
    rows_d = []
    for name, args in {
        next(iter(CONTROLLERS)): CONTROLLERS[next(iter(CONTROLLERS))],
        DOB_NAME: DOB,
    }.items():
        tag = "payload_" + ("dob" if args is DOB else "lqr")
        s = _sil(CIRCLE + args + PAYLOAD, out / f"circle_{tag}.csv")
        e = _legs(_read(out / f"circle_{tag}.csv"), "e")
        tail = e[-len(e) // 5 :]
        rows_d.append(
            f"| {name} | {np.sqrt(np.mean(e**2)) * 1e6:.2f} | {np.abs(e).max() * 1e6:.2f} | "
            f"{np.abs(tail.mean(axis=0)).max() * 1e6:.2f} |"
        )
    lines += [
        "## (b) Circle: radius 10 mm in the horizontal plane through home, period 2 s, "
        "1 s smooth start, 5 s",
        "",
        "| controller | K_P [1/s^2] | K_D [1/s] | RMS joint error [um] | max joint error [um] | "
        "peak leg force [N] |",
        "|---|---:|---:|---:|---:|---:|",
        *rows_b,
        "",
        "## (c) Hold home, 5 N step force along z at 0.5 s",
        "",
        "Overshoot and 2 % settling time of z, in the SIL (quantised wire) and in the "
        "discrete-time loop model (one-period delay, observer, prediction; exact wire).",
        "",
        "| controller | z offset [um] | overshoot [%] | settling [s] | model overshoot [%] | "
        "model settling [s] |",
        "|---|---:|---:|---:|---:|---:|",
        *rows_c,
        "",
        f"With the disturbance observer (pole {dob_omega:g} rad/s) the step force's offset is "
        "cancelled: the observer estimates it as an unmodelled leg acceleration.",
        "",
        "## (d) Circle with a 2 kg payload at the platform COG the controller does not know",
        "",
        "| controller | RMS joint error [um] | max [um] | mean error, last 1 s [um] |",
        "|---|---:|---:|---:|",
        *rows_d,
        "",
    ]
    _plots(out, pulse, pulse0, circles, steps)
    lines += [
        f"Plots: pulse.png, circle.png, step.png. Wall time {time.monotonic() - t_start:.1f} s.",
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return out


def _plots(out: Path, pulse: dict, pulse0: dict, circles: dict, steps: dict) -> None:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    for col, (p, title) in enumerate(((pulse, "gravity on"), (pulse0, "gravity off"))):
        for i in range(6):
            ax[0, col].plot(p["t"], p["dev"][:, i] * 1e3, label=f"L{i + 1}")
            ax[1, col].plot(p["t"], p["Ldot"][:, i] * 1e3, label=f"L{i + 1}")
        ax[0, col].set(title=f"1 N pulse, open loop, {title}", ylabel="leg displacement [mm]")
        ax[1, col].set(xlabel="t [s]", ylabel="leg velocity [mm/s]")
        ax[0, col].legend(ncol=3, fontsize=8)
    fig.savefig(out / "pulse.png", dpi=90)
    plt.close(fig)
    fig, ax = plt.subplots(len(circles), 2, figsize=(12, 9), constrained_layout=True)
    for r, (name, d) in enumerate(circles.items()):
        for i in range(6):
            ax[r, 0].plot(d["t"], d[f"e{i + 1}"] * 1e6, label=f"e{i + 1}")
            ax[r, 1].plot(d["t"], d[f"f_cmd{i + 1}"], label=f"f{i + 1}")
        ax[r, 0].set(title=f"circle: joint errors, {name}", ylabel="[um]")
        ax[r, 1].set(title="leg forces", ylabel="[N]")
    ax[-1, 0].set_xlabel("t [s]")
    ax[-1, 1].set_xlabel("t [s]")
    ax[0, 0].legend(ncol=3, fontsize=7)
    fig.savefig(out / "circle.png", dpi=90)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for name, d in steps.items():
        ax.plot(d["t"], (d["z"] - d["z"][0]) * 1e6, label=name)
    ax.set(title="5 N step force along z at 0.5 s", xlabel="t [s]", ylabel="z - z(0) [um]")
    ax.legend(fontsize=8)
    fig.savefig(out / "step.png", dpi=90)
    plt.close(fig)
