"""`stewart-hil report LOG`: a rig run's LCM log turned into a summary, plots and a table.

Reads the controller's telemetry (CONTROLLER_STATUS, one message per cycle), the plant's true
state (PLANT_TRUTH) and the raw bus (CAN_RAW, from stewart-can2lcm) from an lcm-logger file. The
tracking error of cycle k is the reference the controller computed at SYNC k-1 for SYNC k minus
the length measured at SYNC k; the bus timing comes from the frames' kernel timestamps
(canlog.py). A truncated or damaged log yields the events before the damage and says where it
stopped.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stewart_hil.errors import HilError
from stewart_hil.logs import canlog
from stewart_hil.paths import import_lcm_types, require, within
from stewart_hil.paths import other_version as is_other_version

RUN_STATES = ("booting", "enabling", "running", "reacting", "stopping", "stopped", "failed")
FAULTS = (
    "missing TPDO",
    "implausible position",
    "stale position",
    "forward kinematics failed",
    "drive heartbeat lost",
    "EMCY",
    "stroke limit",
    "force limit",
    "drive left operational",
    "foreign SYNC",
    "conflicting TPDO",
    "drive left operation enabled",
    "CAN bus down",
    "frames not sent",
)


class LogError(HilError):
    """A log that cannot be read at all (missing, not an LCM log, neither telemetry nor frames)."""


@dataclass
class Series:
    """The decoded telemetry, one row per cycle (arrays of shape (n,) or (n, 6))."""

    cycle: np.ndarray
    t_s: np.ndarray
    state: np.ndarray
    faults: np.ndarray
    cause: np.ndarray
    L: np.ndarray
    L_ref: np.ndarray
    f_cmd: np.ndarray
    pose: np.ndarray
    wakeup_ns: np.ndarray
    tpdo_ns: np.ndarray
    compute_ns: np.ndarray
    overruns: np.ndarray
    utime_us: np.ndarray
    loop_stats: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # Welford [s]
    truth_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth_utime_us: np.ndarray = field(default_factory=lambda: np.zeros(0))  # plant's clock
    truth_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    truth_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # applied [N]
    damage: str = ""  # where reading stopped, if the log was damaged
    # events of another version of a type (its fingerprint differs: an older rig's log), skipped
    skipped: str = ""
    frames: canlog.Frames | None = None  # the raw bus, if the log has CAN_RAW

    @property
    def has_telemetry(self) -> bool:
        return self.cycle.size > 0

    @property
    def lockstep(self) -> bool:
        """A lockstep run: every cycle's wake-up latency is exactly 0 (SYNC k+1 goes out as soon
        as cycle k's TPDOs are in; a clock_nanosleep wake-up is never exactly on time)."""
        cyc = self.state >= RUN_STATES.index("enabling")
        return bool(cyc.any() and (self.wakeup_ns[cyc] == 0).all())

    def truth_after_stop(self) -> np.ndarray:
        """Mask of the plant truth messages after the last running cycle's SYNC: the safe stop
        (quick stop ramp, brakes) and after, where the law no longer tracks (both clocks are the
        guest's CLOCK_MONOTONIC)."""
        running = self.state == RUN_STATES.index("running")
        if not running.any() or self.truth_utime_us.size != self.truth_t_s.size:
            return np.zeros(self.truth_t_s.size, dtype=bool)
        return self.truth_utime_us > self.utime_us[running][-1]


def read_log(path: Path) -> Series:
    """Decodes CONTROLLER_STATUS, PLANT_TRUTH and CAN_RAW; stops at the first damaged event."""
    import lcm

    if not path.is_file():
        raise LogError(f"{path}: no such log file")
    types = import_lcm_types()
    rows: list = []
    truth: list = []
    batches: list = []
    damage = ""
    try:
        log = lcm.EventLog(str(path), "r")
    except (OSError, ValueError) as e:
        raise LogError(f"{path}: not an LCM log ({e})") from e
    n_events = good_end = 0
    decoders = {
        "CONTROLLER_STATUS": (types.controller_status_t, rows),
        "PLANT_TRUTH": (types.plant_truth_t, truth),
        canlog.CAN_CHANNEL: (types.can_batch_t, batches),
    }
    other_version: dict[str, int] = {}
    try:
        while True:
            try:
                ev = log.read_next_event()
            except (OSError, ValueError) as e:
                damage = f"event {n_events + 1} (after {n_events} good events): {e}"
                break
            if ev is None:
                # lcm stops quietly at a partial or damaged event: compare with the file size.
                at, size = good_end, path.stat().st_size
                if at < size:
                    damage = (
                        f"byte {at} of {size}, after {n_events} good events (truncated or "
                        "damaged; the rest is ignored)"
                    )
                break
            n_events += 1
            good_end = log.tell()
            if ev.channel not in decoders:
                continue
            kind, into = decoders[ev.channel]
            if is_other_version(kind, ev.data):
                other_version[ev.channel] = other_version.get(ev.channel, 0) + 1
                continue
            try:
                into.append(kind.decode(ev.data))
            except ValueError as e:
                damage = f"event {n_events} on {ev.channel}: cannot decode ({e})"
                break
    finally:
        log.close()
    skipped = "; ".join(
        f"{n} {ch} events of another version of its type (an older log), skipped"
        for ch, n in other_version.items()
    )
    if not rows and not batches:
        why = f"; reading stopped at {damage}" if damage else ""
        why += f"; {skipped}" if skipped else ""
        raise LogError(f"{path}: neither CONTROLLER_STATUS nor {canlog.CAN_CHANNEL} messages{why}")
    rows.sort(key=lambda m: m.cycle)

    def col(name: str, dtype: type = float) -> np.ndarray:
        a = np.array([getattr(m, name) for m in rows], dtype=dtype)
        vector = name in ("leg_length_m", "leg_length_ref_m", "force_cmd_n", "pose_m_rad")
        return a.reshape(-1, 6) if vector else a

    return Series(
        cycle=col("cycle", int),
        t_s=col("t_s"),
        state=col("run_state", int),
        faults=col("faults", int),
        cause=col("cause", int),
        L=col("leg_length_m"),
        L_ref=col("leg_length_ref_m"),
        f_cmd=col("force_cmd_n"),
        pose=col("pose_m_rad"),
        wakeup_ns=col("wakeup_latency_ns", int),
        tpdo_ns=col("tpdo_last_after_sync_ns", int),
        compute_ns=col("compute_ns", int),
        overruns=col("overruns", int),
        utime_us=col("utime", int),
        loop_stats=np.array(
            [(m.period_mean_s, m.period_std_s, m.exec_mean_s, m.exec_std_s) for m in rows]
        ).reshape(-1, 4),
        truth_t_s=np.array([m.t_s for m in truth], dtype=float),
        truth_utime_us=np.array([m.utime for m in truth], dtype=float),
        truth_pose=np.array([m.pose_m_rad for m in truth], dtype=float).reshape(-1, 6),
        truth_force=np.array([m.force_applied_n for m in truth], dtype=float).reshape(-1, 6),
        damage=damage,
        skipped=skipped,
        frames=canlog.frames_from_batches(batches) if batches else None,
    )


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else 0.0


def summarize(s: Series, cycles: canlog.Cycles | None = None) -> dict:
    """The run's figures: tracking, forces, faults, timing (all from the log); "bus" holds the
    figures of the raw frames if the log has them (`cycles`: their SYNC windows, if known)."""
    out: dict = {}
    if s.has_telemetry:
        out.update(_telemetry_summary(s))
    out["log_damage"] = s.damage
    out["log_skipped"] = s.skipped
    if s.frames is not None:
        out["bus"] = canlog.bus_summary(
            s.frames, cycles or canlog.cycles(s.frames), lockstep=s.lockstep
        )
    return out


def _telemetry_summary(s: Series) -> dict:
    running = s.state == RUN_STATES.index("running")
    # e_k = L_ref(k-1) - L(k) on consecutive running cycles.
    both = running[1:] & running[:-1] & (np.diff(s.cycle) == 1)
    e = s.L_ref[:-1][both] - s.L[1:][both]
    cause_bits = int(np.bitwise_or.reduce(s.cause)) if s.cause.size else 0
    causes = [FAULTS[k] for k in range(len(FAULTS)) if cause_bits & (1 << k)]
    seen = int(np.bitwise_or.reduce(s.faults)) if s.faults.size else 0
    cyc = s.state >= RUN_STATES.index("enabling")
    wake = s.wakeup_ns[cyc] / 1e3
    tpdo = s.tpdo_ns[cyc & (s.tpdo_ns >= 0)] / 1e3
    comp = s.compute_ns[cyc] / 1e3
    sync_period = np.diff(s.utime_us[cyc]) / 1e3 if cyc.sum() > 1 else np.zeros(0)
    out = {
        "cycles": int(s.cycle.size),
        "running_cycles": int(running.sum()),
        "duration_running_s": float(running.sum())
        * (float(np.median(np.diff(s.t_s[running]))) if running.sum() > 1 else 0.0),
        "final_state": RUN_STATES[int(s.state[-1])] if 0 <= s.state[-1] < len(RUN_STATES) else "?",
        "rms_error_um": float(np.sqrt(np.mean(e**2)) * 1e6) if e.size else 0.0,
        "max_error_um": float(np.max(np.abs(e)) * 1e6) if e.size else 0.0,
        "peak_force_N": float(np.max(np.abs(s.f_cmd[running]))) if running.any() else 0.0,
        "reaction": bool(causes),
        "reaction_cause": ", ".join(causes),
        "faults_seen": [FAULTS[k] for k in range(len(FAULTS)) if seen & (1 << k)],
        "overruns": int(s.overruns[-1]),
        "clock": "lockstep" if s.lockstep else "realtime",
        "tpdo_after_sync_p50_us": _pct(tpdo, 50),
        "tpdo_after_sync_p99_us": _pct(tpdo, 99),
        "compute_p50_us": _pct(comp, 50),
        "compute_p99_us": _pct(comp, 99),
        "plant_truth_messages": int(s.truth_t_s.size),
        # Where the drawn platform comes from: without plant truth (external drives) the
        # controller's FK of the measured lengths is all there is.
        "pose_source": "plant truth" if s.truth_t_s.size else "controller FK (no plant truth)",
        # The controller's running statistics (Welford, constant memory) at its last cycle.
        "loop_period_mean_ms": float(s.loop_stats[-1, 0]) * 1e3,
        "loop_exec_mean_us": float(s.loop_stats[-1, 2]) * 1e6,
        "loop_exec_std_us": float(s.loop_stats[-1, 3]) * 1e6,
    }
    if s.lockstep:
        # No clock paces a lockstep loop: SYNC k+1 leaves once cycle k's TPDOs are in, so the
        # intervals are the loop's own pace (the plant's compute, the guest's speed), not jitter.
        out["sync_pace_mean_ms"] = float(np.mean(sync_period)) if sync_period.size else 0.0
        out["sync_pace_p01_ms"] = _pct(sync_period, 1)
        out["sync_pace_p99_ms"] = _pct(sync_period, 99)
    else:
        out["wakeup_latency_p50_us"] = _pct(wake, 50)
        out["wakeup_latency_p99_us"] = _pct(wake, 99)
        out["sync_period_mean_ms"] = float(np.mean(sync_period)) if sync_period.size else 0.0
        out["sync_period_std_ms"] = float(np.std(sync_period)) if sync_period.size else 0.0
        out["loop_period_std_us"] = float(s.loop_stats[-1, 1]) * 1e6
    return out


# What report() adds to summarize()'s figures of the log: where the run came from, the
# processes' own summaries, the files of the run folder, and the verdict over all of it.
RUN_KEYS = ("verdict", "verdict_reasons", "provenance", "processes", "files")


def verdict(summary: dict) -> list[str]:
    """What went wrong in a run, each in words; an empty list is a clean run: ended in the safe
    stop of its end, no supervisor reaction (or only under injected faults), no overrun, every
    frame and cycle in the log, no allocation in the tick, nothing dropped by a socket."""
    s = summary
    problems = []
    if s.get("log_damage"):
        problems.append(f"log damaged: read up to {s['log_damage']}")
    if "cycles" not in s:
        problems.append("no controller telemetry in the log")
    else:
        if s["running_cycles"] == 0:
            problems.append("the law never ran (no running cycle)")
        if s["final_state"] != "stopped":
            problems.append(f"ended in state {s['final_state']}, not stopped")
        if s["reaction"] and "faultbridge" not in s.get("processes", {}):
            problems.append(f"the supervisor reacted ({s['reaction_cause']})")
        if s["overruns"]:
            problems.append(f"{s['overruns']} overruns")
    bus = s.get("bus", {})
    for key, what in (
        ("frames_missing_from_log", "frames missing from the log"),
        ("bridge_kernel_drops", "frames dropped by the bridge's socket"),
        ("bridge_own_drops", "frames dropped by the bridge"),
    ):
        if bus.get(key):
            problems.append(f"{bus[key]} {what}")
    ctl = s.get("processes", {}).get("controller", {})
    if ctl.get("allocations_in_tick"):
        problems.append(f"{ctl['allocations_in_tick']} allocations in the tick")
    if ctl.get("kernel_drops"):
        problems.append(f"{ctl['kernel_drops']} frames dropped by the controller's socket")
    if "cycles" in s and ctl and ctl.get("lcm_published") != ctl.get("cycles"):
        problems.append(
            f"telemetry of {ctl.get('cycles', 0) - ctl.get('lcm_published', 0)} cycles unpublished"
        )
    return problems


def verdict_line(summary: dict) -> str:
    """'verdict: ok (...)' or 'verdict: PROBLEM: ...', the printed summary's first line."""
    reasons = verdict(summary)
    if reasons:
        return "verdict: PROBLEM: " + "; ".join(reasons)
    s = summary
    if "cycles" not in s:
        return "verdict: ok (the bus only: no controller telemetry expected)"
    reacted = f", reacted under injected faults ({s['reaction_cause']})" if s["reaction"] else ""
    return (
        f"verdict: ok ({s['running_cycles']} running cycles to the safe stop{reacted}, "
        f"no overrun, every logged frame and cycle in the log)"
    )


def summary_text(summary: dict) -> str:
    """The printed form (the same text `stewart-hil run` prints)."""
    s = summary
    lines = (
        []
        if "cycles" not in s
        else [
            f"cycles: {s['cycles']} ({s['running_cycles']} running, "
            f"{s['duration_running_s']:.3f} s); final state: {s['final_state']}",
            f"tracking error (leg length): rms {s['rms_error_um']:.2f} um, "
            f"max {s['max_error_um']:.2f} um; peak force {s['peak_force_N']:.1f} N",
            "supervisor: "
            + (f"reacted ({s['reaction_cause']})" if s["reaction"] else "no reaction")
            + (f"; faults seen: {', '.join(s['faults_seen'])}" if s["faults_seen"] else ""),
            (
                "timing (lockstep: no wake-up latency, each SYNC follows the last TPDOs at once): "
                if s.get("clock") == "lockstep"
                else f"timing: wake-up latency p50 {s['wakeup_latency_p50_us']:.0f} us, "
                f"p99 {s['wakeup_latency_p99_us']:.0f} us; "
            )
            + "TPDO after SYNC p50 "
            f"{s['tpdo_after_sync_p50_us']:.0f} us, p99 {s['tpdo_after_sync_p99_us']:.0f} us; "
            f"compute p50 {s['compute_p50_us']:.0f} us, p99 {s['compute_p99_us']:.0f} us; "
            f"overruns {s['overruns']}",
            (
                f"pace (lockstep, controller clock; the loop's own, not a clock's jitter): a SYNC "
                f"every {s['sync_pace_mean_ms']:.3f} ms of wall time on average (p1 "
                f"{s['sync_pace_p01_ms']:.3f} ms, p99 {s['sync_pace_p99_ms']:.3f} ms); "
                f"execution {s['loop_exec_mean_us']:.1f} +- {s['loop_exec_std_us']:.1f} us"
                if s.get("clock") == "lockstep"
                else f"SYNC period (controller clock): mean {s['sync_period_mean_ms']:.4f} ms, "
                f"std {s['sync_period_std_ms']:.4f} ms; loop statistics (Welford): period "
                f"{s['loop_period_mean_ms']:.4f} ms +- {s['loop_period_std_us']:.1f} us, "
                f"execution {s['loop_exec_mean_us']:.1f} +- {s['loop_exec_std_us']:.1f} us"
            ),
            f"platform pose: {s.get('pose_source', 'plant truth')} "
            f"({s.get('plant_truth_messages', 0)} plant truth messages)",
        ]
    )
    if "bus" in s:
        lines += canlog.bus_text(s["bus"])
    if "verdict" in s:
        lines.insert(0, verdict_line(s))
    if s["log_damage"]:
        lines.append(f"log damaged: read up to {s['log_damage']}")
    if s.get("log_skipped"):
        lines.append(f"log: {s['log_skipped']}")
    return "\n".join(lines)


def _plots(s: Series, out: Path) -> list[Path]:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    # The cycle that enters running still has t_s = -1 (the law takes over at the next one).
    running = (s.state == RUN_STATES.index("running")) & (s.t_s >= 0)
    both = running[1:] & running[:-1] & (np.diff(s.cycle) == 1)
    t = s.t_s[1:][both]
    e = (s.L_ref[:-1][both] - s.L[1:][both]) * 1e6
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for i in range(6):
        ax[0].plot(t, e[:, i], lw=0.8, label=f"leg {i + 1}")
        ax[1].plot(s.t_s[running], s.f_cmd[running, i], lw=0.8)
    ax[0].set_ylabel("L_ref - L [um]")
    ax[0].legend(ncol=6, fontsize=7)
    ax[1].set_ylabel("commanded force [N]")
    if not s.lockstep:
        ax[2].plot(s.t_s[running], s.wakeup_ns[running] / 1e3, lw=0.6, label="wake-up latency")
    tp = running & (s.tpdo_ns >= 0)
    ax[2].plot(s.t_s[tp], s.tpdo_ns[tp] / 1e3, lw=0.6, label="last TPDO after SYNC")
    ax[2].set_ylabel("[us]")
    if s.lockstep:
        ax[2].set_title(
            "lockstep: no wake-up latency; the TPDO time is the plant's compute time, not bus "
            "timing",
            fontsize=8,
        )
    ax[2].set_xlabel("t since the law took over [s]")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "tracking.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    ax[0].plot(s.pose[running, 0] * 1e3, s.pose[running, 1] * 1e3, lw=0.8, label="measured (FK)")
    if s.truth_pose.size:
        after = s.truth_after_stop()
        tr = s.truth_pose * 1e3
        ax[0].plot(tr[~after, 0], tr[~after, 1], lw=0.6, ls="--", label="plant truth")
        if after.any():
            ax[0].plot(
                tr[after, 0],
                tr[after, 1],
                lw=1.2,
                color="tab:red",
                label="plant truth after the safe stop began",
            )
    if not s.truth_pose.size:
        ax[0].set_title(
            "no plant truth in this log (external drives): the controller's FK only", fontsize=8
        )
    ax[0].set_xlabel("x [mm]")
    ax[0].set_ylabel("y [mm]")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].legend(fontsize=7)
    cyc = s.state >= RUN_STATES.index("enabling")
    if s.lockstep:
        ax[1].axis("off")
        ax[1].text(
            0.5,
            0.5,
            "lockstep run: no wake-up latency to show\n(SYNC k+1 goes out as soon as the TPDOs "
            "of cycle k are in;\nthe realtime figures: ./hil timing, docs/timing.md)",
            ha="center",
            va="center",
            fontsize=9,
        )
    else:
        ax[1].hist(s.wakeup_ns[cyc] / 1e3, bins=60)
        ax[1].set_xlabel("wake-up latency [us]")
        ax[1].set_ylabel("cycles")
    fig.tight_layout()
    paths.append(out / "platform_and_latency.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _table(summary: dict) -> list[str]:
    """The summary's figures as a markdown table (telemetry first, then the bus)."""
    rows = [(k, v) for k, v in summary.items() if isinstance(v, (int, float)) and k != "bus"]
    rows += [
        (f"bus.{k}", v) for k, v in summary.get("bus", {}).items() if isinstance(v, (int, float))
    ]
    out = ["| figure | value |", "|---|---|"]
    out += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in rows]
    return [*out, ""]


def _telemetry_csv(s: Series, path: Path) -> None:
    cols = ["cycle", "t_s", "run_state", "faults", "cause", "wakeup_latency_ns"]
    cols += ["tpdo_last_after_sync_ns", "compute_ns", "overruns"]
    cols += [f"{n}_{i + 1}" for n in ("L_m", "L_ref_m", "force_N", "pose") for i in range(6)]
    data = [s.cycle, s.t_s, s.state, s.faults, s.cause, s.wakeup_ns, s.tpdo_ns, s.compute_ns]
    data.append(s.overruns)
    with path.open("w") as f:
        f.write(",".join(cols) + "\n")
        for k in range(s.cycle.size):
            row = [repr(v.item()) for v in (d[k] for d in data)]
            row += [repr(float(v)) for m in (s.L, s.L_ref, s.f_cmd, s.pose) for v in m[k]]
            f.write(",".join(row) + "\n")


def export(
    log: Path, csv_dir: Path | None, candump: Path | None, iface: str = "vcan0"
) -> list[str]:
    """Writes the log's decoded series as CSV (telemetry.csv, frames.csv, cycles.csv) into
    `csv_dir` and/or its frames as a can-utils log `candump`; returns what was written."""
    s = read_log(log)
    done = []
    if s.damage:
        done.append(f"log damaged: read up to {s.damage}")
    if s.skipped:
        done.append(f"log: {s.skipped}")
    if csv_dir:
        csv_dir.mkdir(parents=True, exist_ok=True)
        if s.has_telemetry:
            _telemetry_csv(s, csv_dir / "telemetry.csv")
            done.append(f"{csv_dir / 'telemetry.csv'}: {s.cycle.size} cycles")
        if s.frames is not None:
            c = canlog.cycles(s.frames)
            fpath, cpath = canlog.write_csv(s.frames, c, csv_dir)
            done.append(f"{fpath}: {s.frames.n} frames")
            done.append(f"{cpath}: {c.interval_ns.size} SYNC windows")
    if candump:
        if s.frames is None:
            raise LogError(f"{log}: no {canlog.CAN_CHANNEL} messages: nothing to write as candump")
        n = canlog.write_candump(s.frames, candump, iface)
        done.append(f"{candump}: {n} frames (replay: canplayer -I {candump} {iface}={iface})")
    return done


def report(log: Path, out: Path | None = None, plots: bool = True, run: dict | None = None) -> dict:
    """Reads `log`, writes summary.json, summary.md and (with `plots`) PNG plots into `out`
    (default: the log's directory) and returns the summary: summarize()'s figures, and
    RUN_KEYS: `run`'s provenance and processes (a rig run's; none for a bare log), the files
    (relative to `out`), and the verdict over all of them."""
    s = read_log(log)
    out = out or log.parent
    out.mkdir(parents=True, exist_ok=True)
    cycles = canlog.cycles(s.frames) if s.frames is not None else None
    summary = summarize(s, cycles)
    summary["provenance"] = (run or {}).get("provenance", {})
    summary["processes"] = (run or {}).get("processes", {})
    summary["files"] = {
        "log": str(within(log, out)),
        **{k: str(within(Path(v), out)) for k, v in (run or {}).get("files", {}).items()},
    }
    summary["verdict_reasons"] = verdict(summary)
    summary["verdict"] = "problem" if summary["verdict_reasons"] else "ok"
    # Written before the plots: without matplotlib (the [plots] extra) the figures are kept.
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    pngs = _plots(s, out) if s.has_telemetry and plots else []
    if cycles is not None and plots:
        pngs += canlog.plots(cycles, out, lockstep=s.lockstep)
    md = ["# Rig run", "", f"Log: `{within(log, out)}`", "", "```", summary_text(summary)]
    md += ["```", ""]
    md += _table(summary)
    md += [f"![{p.stem}]({p.name})" for p in pngs]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    return summary
