"""`stewart-hil report LOG --animate`: the platform of a run, frame by frame.

Left, the rig in 3D from plant truth: the base, the six legs coloured by the force the
actuators apply (blue pulls, red pushes), the moving platform; the controller's FK pose and the
reference pose (the pose whose legs have the controller's reference lengths) as outlines.
Right, the platform origin's x-y path in mm (the motion is 10 mm on a 0.4 m rig: invisible in
3D at scale), truth, FK and reference, with the current point. The title carries the time and
the supervisor's state. MP4 where ffmpeg exists, GIF otherwise. A log without plant truth (a run
on external drives) draws the controller's FK pose and commanded forces instead, and says so.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from stewart_hil import model
from stewart_hil.logs.report import RUN_STATES, LogError, Series, read_log
from stewart_hil.paths import require
from stewart_hil.viz.scene import platform_points as _corners

FPS = 20  # frames per second of plant time, shown at real speed


def _lengths(pose: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(_corners(pose, a) - b, axis=1)


def pose_from_lengths(L: np.ndarray, guess: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Forward kinematics by Newton from `guess` with a finite-difference Jacobian (for
    drawing only: a few iterations from a pose micrometres away)."""
    x = guess.astype(float).copy()
    for _ in range(6):
        r = _lengths(x, a, b) - L
        if np.max(np.abs(r)) < 1e-10:
            break
        J = np.empty((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = 1e-7
            J[:, j] = (_lengths(x + d, a, b) - _lengths(x - d, a, b)) / 2e-7
        x -= np.linalg.solve(J, r)
    return x


def animate(log: Path, out_dir: Path, seconds: float | None = None) -> Path:
    """Renders the run of `log` into out_dir/animation.mp4 (or .gif); returns the file."""
    s = read_log(log)
    if not s.has_telemetry:
        raise LogError(f"{log}: an animation needs CONTROLLER_STATUS messages")
    if s.truth_pose.size == 0:
        return render(fk_as_truth(s), out_dir, seconds, source=FK_SOURCE)
    return render(s, out_dir, seconds)


# What stands in for plant truth where a log has none (external drives).
FK_SOURCE = "controller FK (no plant truth: external drives)"


def fk_as_truth(s: Series) -> Series:
    """`s` with the controller's FK pose and commanded forces in place of plant truth, on the
    controller's clock: what a run on drives the rig did not start can show."""
    import dataclasses

    t = (s.utime_us - s.utime_us[0]) * 1e-6
    return dataclasses.replace(
        s, truth_t_s=t, truth_utime_us=s.utime_us, truth_pose=s.pose, truth_force=s.f_cmd
    )


def render(
    s: Series, out_dir: Path, seconds: float | None = None, source: str = "plant truth"
) -> Path:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation, cm, colors

    p = model.params()
    a, b = np.array(p["a"]), np.array(p["b"])
    f_abs = np.abs(s.truth_force).max() if s.truth_force.size else 1.0
    norm = colors.Normalize(vmin=-f_abs, vmax=f_abs)
    cmap = matplotlib.colormaps["coolwarm"]
    # The time axis is the plant's simulated time (in lockstep slower than the wall clock);
    # each frame's controller cycle is the last one sent before that truth message (both
    # processes stamp CLOCK_MONOTONIC of the same machine).
    t_truth = s.truth_t_s - s.truth_t_s[0]
    duration = float(t_truth[-1]) if seconds is None else min(seconds, float(t_truth[-1]))
    times = np.arange(0.0, duration, 1.0 / FPS)
    idx_truth = np.searchsorted(t_truth, times).clip(0, t_truth.size - 1)
    at = s.truth_utime_us[idx_truth]
    idx_ctl = (np.searchsorted(s.utime_us, at, side="right") - 1).clip(0, s.utime_us.size - 1)
    running = s.state == RUN_STATES.index("running")
    # The reference pose of each shown cycle, from its reference lengths (running cycles only).
    ref = {}
    for k in np.unique(idx_ctl):
        if running[k] and np.all(s.L_ref[k] > 0):
            ref[k] = pose_from_lengths(s.L_ref[k], s.pose[k], a, b)

    fig = plt.figure(figsize=(11, 5.2))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    fig.colorbar(
        cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=ax3,
        shrink=0.6,
        location="left",
        pad=0.02,
        label="applied leg force [N]" if source == "plant truth" else "commanded force [N]",
    )
    tr_mm = s.truth_pose[:, :2] * 1e3
    ax2.plot(tr_mm[:, 0], tr_mm[:, 1], lw=0.5, color="0.7", label=f"{source} (whole run)")
    ax2.set_xlabel("x [mm]")
    ax2.set_ylabel("y [mm]")
    ax2.set_aspect("equal", adjustable="datalim")
    (truth_pt,) = ax2.plot([], [], "o", color="k", label=source)
    (fk_pt,) = ax2.plot([], [], "x", color="tab:blue", label="controller FK")
    (ref_pt,) = ax2.plot([], [], "+", color="tab:green", ms=10, label="reference")
    ax2.legend(fontsize=7, loc="upper right")

    def draw(i: int) -> list:
        ax3.cla()
        kt, kc = idx_truth[i], idx_ctl[i]
        pose = s.truth_pose[kt]
        A = _corners(pose, a)
        base = np.vstack([b, b[:1]])
        ax3.plot(base[:, 0], base[:, 1], base[:, 2], color="0.3")
        for j in range(6):
            f = s.truth_force[kt, j] if s.truth_force.size else 0.0
            ax3.plot(*zip(b[j], A[j], strict=True), color=cmap(norm(f)), lw=3)
        ring = np.vstack([A, A[:1]])
        ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="k", lw=2)
        fk = np.vstack([_corners(s.pose[kc], a), _corners(s.pose[kc], a)[:1]])
        ax3.plot(fk[:, 0], fk[:, 1], fk[:, 2], color="tab:blue", ls="--", lw=1)
        if kc in ref:
            rc = _corners(ref[kc], a)
            rc = np.vstack([rc, rc[:1]])
            ax3.plot(rc[:, 0], rc[:, 1], rc[:, 2], color="tab:green", ls=":", lw=1)
        ax3.set_xlim(-0.45, 0.65)
        ax3.set_ylim(-0.5, 0.6)
        ax3.set_zlim(-0.1, 0.6)
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
        truth_pt.set_data([pose[0] * 1e3], [pose[1] * 1e3])
        fk_pt.set_data([s.pose[kc, 0] * 1e3], [s.pose[kc, 1] * 1e3])
        r = ref.get(kc)
        ref_pt.set_data(
            [r[0] * 1e3] if r is not None else [], [r[1] * 1e3] if r is not None else []
        )
        st = s.state[kc]
        state = RUN_STATES[st] if 0 <= st < len(RUN_STATES) else "?"
        after = "  (after the safe stop began)" if s.truth_after_stop()[kt] else ""
        clock = "plant" if source == "plant truth" else "controller"
        fig.suptitle(
            f"{clock} t = {times[i]:5.2f} s   cycle {s.cycle[kc]}   supervisor: {state}{after}"
            + ("" if source == "plant truth" else f"\nthe platform drawn: {source}"),
            fontsize=10,
        )
        return [truth_pt, fk_pt, ref_pt]

    anim = animation.FuncAnimation(fig, draw, frames=len(times), blit=False)
    out_dir.mkdir(parents=True, exist_ok=True)
    if shutil.which("ffmpeg"):
        path = out_dir / "animation.mp4"
        anim.save(str(path), writer=animation.FFMpegWriter(fps=FPS, bitrate=1800))
    else:
        path = out_dir / "animation.gif"
        anim.save(str(path), writer=animation.PillowWriter(fps=FPS))
    plt.close(fig)
    return path
