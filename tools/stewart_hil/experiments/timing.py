"""`stewart-hil timing`: the rig's timing measured against cyclictest in the same environment.

For each rate (and with/without CPU load, classic or FD bus), three rig sessions (lcm-logger,
stewart-can2lcm and a fresh realtime stewart-plant on one CPU each time): the baseline's first
half, stewart-controller holding the platform with the wall clock at SCHED_FIFO on its CPU, the
baseline's second half. In each half the same controller and rig file, one priority below,
hold the platform as the traffic source (the plant answers, bridge and logger record) while
cyclictest measures on the controller's CPU at its interval and priority: the run's environment
minus the controller's own timing. The halves are pooled. Each point gives the controller's
wake-up latency next to cyclictest's, SYNC jitter from the bridge's kernel timestamps, TPDO
arrival after SYNC, compute per tick, missed and late cycles, the longest run of them, bus load
(the calculator's worst case and the observed), drops, and per phase the frame rate and the
processes' CPU time. `evaluate()` holds the checks the timing tests assert (docs/timing.md says
where each bound comes from).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from stewart_hil.experiments import cyclictest
from stewart_hil.experiments.busload import busload
from stewart_hil.logs import canlog, report
from stewart_hil.paths import (
    RESULTS_DIR,
    ROOT,
    bin_dir,
    binary,
    require,
    use_mpl_config_dir,
    write_rig_variant,
)
from stewart_hil.rig.run import (
    IFACE,
    LCM_URL,
    RigError,
    _settle,
    _stop,
    _wait_for,
    in_guest,
    start_bridge,
    start_logger,
)

PRIORITY = 80  # the controller's SCHED_FIFO priority (config controller.fifo_priority)
STALL_PRIORITY = 90  # the negative control's, above the controller's
# The latency ratio bound: the controller's p99 wake-up latency over cyclictest's p99, same
# run, same CPU, interval and priority (the baseline with the rig's traffic). A p99 of 1000
# heavy-tailed samples moves a lot between runs. 13 healthy runs of the CI's point in the TCG
# guest measured 0.45-2.45 (log mean -0.049, log sd 0.469); the one-sided 1-in-200 prediction
# bound of a log-normal fit, exp(m + t(0.995, 12) s sqrt(1 + 1/13)) (prediction_bound), is 4.21,
# so 4.3. The stalled negative control measured 8.6-11.8 on a quiet host (docs/timing.md "False
# alarms"), and the late wake-up check separates it by far more. The goal of 1.1 is for a
# real-time machine.
K_P99 = 4.3
# Other frames (SDO, NMT, EMCY) at the worst case of an 8-byte classic frame [bit times]:
# 8 n + 47 + floor((33 + 8 n) / 4) for n = 8 (can_protocol/spec.md, bus-load section).
OTHER_FRAME_BITS = 135


@dataclass
class Point:
    """One measured point (figures in us unless named otherwise)."""

    env: str
    rate_hz: float
    load: bool
    fd: bool
    stalled: bool = False
    repeat: int = 0
    refused: str = ""  # why the point did not run (e.g. the bus budget)
    cycles: int = 0
    cyc_p50_us: float = 0.0
    cyc_p99_us: float = 0.0
    cyc_p999_us: float = 0.0
    cyc_late_fraction: float = 0.0  # cyclictest wake-ups later than T/2
    ctl_p50_us: float = 0.0
    ctl_p99_us: float = 0.0
    ctl_p999_us: float = 0.0
    ctl_wake_late_fraction: float = 0.0  # controller wake-ups later than T/2
    late_cycle_fraction: float = 0.0  # the controller's: woke > T/2 late or a TPDO missed
    # The controller's own timing misses: cycles woken > T/2 late plus skipped periods, over
    # all grid periods (what cyclictest's fraction > T/2 is the baseline of).
    missed_fraction: float = 0.0
    miss_factor: float = 1.0  # variance factor of the misses' correlation (miss_factor())
    wake_miss_factor: float = 1.0  # the same for the late wake-ups alone (the asserted check)
    grid_periods: int = 0  # executed cycles plus the periods skipped between them
    longest_late_run: int = 0
    overruns: int = 0
    period_mean_ms: float = 0.0  # Welford, from the controller
    period_std_us: float = 0.0
    exec_mean_us: float = 0.0
    exec_std_us: float = 0.0
    compute_p50_us: float = 0.0
    compute_p99_us: float = 0.0
    tpdo_p50_us: float = 0.0
    tpdo_p99_us: float = 0.0
    sync_jitter_std_us: float = 0.0
    sync_jitter_p01_us: float = 0.0
    sync_jitter_p99_us: float = 0.0
    sync_closer_than_half: int = 0
    bus_load_worst_percent: float = 0.0
    bus_load_observed_percent: float = 0.0
    kernel_drops: int = 0  # controller + plant + bridge
    bridge_own_drops: int = 0
    frames_missing_from_log: int = 0
    reaction: str = ""
    out: str = ""
    baseline: str = "traffic"  # cyclictest's environment: "traffic" or "idle" (run_point)
    # Per phase (before, run, after): frames on the bus per second and each process's CPU
    # time over the phase's window [% of one CPU] (docs/timing.md, "The baseline").
    frames_per_s: dict[str, float] = field(default_factory=dict)
    cpu_percent: dict[str, dict[str, float]] = field(default_factory=dict)
    wake_us: list[float] = field(default_factory=list, repr=False)
    jitter_us: list[float] = field(default_factory=list, repr=False)

    @property
    def period_us(self) -> float:
        return 1e6 / self.rate_hz

    @property
    def name(self) -> str:
        return (
            f"{self.rate_hz:g}Hz{'-load' if self.load else ''}{'-fd' if self.fd else ''}"
            f"{'-stalled' if self.stalled else ''}{'-idle' if self.baseline == 'idle' else ''}"
            f"{f'-r{self.repeat}' if self.repeat else ''}"
        )


@dataclass
class Verdict:
    check: str
    ok: bool
    detail: str


def late_margin(p_ctl: float, p_base: float, n: int, factor: float = 1.0) -> float:
    """How much larger than the baseline's late fraction the controller's may be, from a
    two-sample test of "both fractions are equal": one period (1/n, the fraction's quantum)
    plus three standard deviations of the difference of two fractions of n grid periods each,
    sqrt(2 p (1 - p) f / n), with p the pooled fraction (p_ctl + p_base) / 2, at least one
    sample's worth (1/n), and f the variance factor of correlated misses (`miss_factor`): the
    guest's freezes of 20-40 ms cost a few consecutive periods at once. 3 sigma: a controller
    as good as the baseline fails with a probability of about 0.1 %."""
    p = max((p_ctl + p_base) / 2.0, 1.0 / n)
    return 1.0 / n + 3.0 * math.sqrt(2.0 * p * (1.0 - p) * max(factor, 1.0) / n)


def miss_factor(missed: np.ndarray) -> float:
    """Variance factor of a fraction of a 0/1 sequence modelled as a two-state Markov chain:
    (1 + l) / (1 - l), l = 1 - 1/L - 1/M the lag-one correlation, L and M the mean lengths of
    the runs of misses and of the runs between them. Isolated misses give 1, runs of L misses
    far apart give 2 L - 1; anti-correlated or saturated sequences give 1 (never below)."""
    runs: dict[bool, list[int]] = {True: [], False: []}
    prev, length = None, 0
    for x in missed.astype(bool):
        if x == prev:
            length += 1
        else:
            if prev is not None:
                runs[bool(prev)].append(length)
            prev, length = x, 1
    if prev is not None:
        runs[bool(prev)].append(length)
    if not runs[True] or not runs[False]:
        return 1.0
    lag = 1.0 - 1.0 / float(np.mean(runs[True])) - 1.0 / float(np.mean(runs[False]))
    lag = min(max(lag, 0.0), 0.999)
    return (1.0 + lag) / (1.0 - lag)


def evaluate(pt: Point, k: float = K_P99) -> list[Verdict]:
    """The timing tests' checks, each relative to the same run's baseline or to the period.
    The wake-up check compares like with like: the controller's cycles woken more than T/2
    late against cyclictest's wake-ups later than T/2 (both a timer wake-up at the same
    priority on the same CPU). The skipped periods are reported (missed_fraction), not
    asserted: they also count the cycle's own work (the TPDO wait, up to T/2 after SYNC, and
    the tick) pushed past the next deadline, which no wake-up baseline measures
    (docs/timing.md, "Why the skipped periods are not asserted")."""
    n = max(pt.cycles, 1)
    margin = late_margin(pt.ctl_wake_late_fraction, pt.cyc_late_fraction, n, pt.wake_miss_factor)
    return [
        Verdict(
            "p99 wake-up latency <= k x cyclictest p99",
            pt.ctl_p99_us <= k * pt.cyc_p99_us,
            f"{pt.ctl_p99_us:.0f} us vs {k:g} x {pt.cyc_p99_us:.0f} us",
        ),
        Verdict(
            "late wake-up fraction <= cyclictest's late fraction + margin",
            pt.ctl_wake_late_fraction <= pt.cyc_late_fraction + margin,
            f"{pt.ctl_wake_late_fraction:.4f} vs {pt.cyc_late_fraction:.4f} + {margin:.4f}",
        ),
        Verdict(
            "no two SYNCs closer than half a period",
            pt.sync_closer_than_half == 0,
            f"{pt.sync_closer_than_half} intervals < {pt.period_us / 2:.0f} us",
        ),
        Verdict(
            "zero kernel drops",
            pt.kernel_drops == 0 and pt.bridge_own_drops == 0,
            f"kernel {pt.kernel_drops}, bridge {pt.bridge_own_drops}",
        ),
    ]


# One false alarm in this many healthy runs is what the CI's bounds are derived for
# (docs/timing.md, "False alarms").
FALSE_ALARM_RUNS = 200


def wake_z(pt: Point) -> float:
    """The late wake-up check's statistic in standard deviations: (controller - cyclictest -
    1/n) / sqrt(2 p (1 - p) f / n), the check passes while it is <= 3 (late_margin)."""
    n = max(pt.cycles, 1)
    p = max((pt.ctl_wake_late_fraction + pt.cyc_late_fraction) / 2.0, 1.0 / n)
    sigma = math.sqrt(2.0 * p * (1.0 - p) * max(pt.wake_miss_factor, 1.0) / n)
    return (pt.ctl_wake_late_fraction - pt.cyc_late_fraction - 1.0 / n) / sigma


def prediction_bound(x: np.ndarray, runs: int = FALSE_ALARM_RUNS) -> float:
    """One-sided upper prediction bound for the next of a normal sample like `x`, exceeded with
    probability 1/runs: mean + t(1 - 1/runs, N - 1) sd sqrt(1 + 1/N) (Student's t, so that the
    few runs' uncertainty of mean and sd is included)."""
    from scipy import stats

    n = x.size
    t = float(stats.t.ppf(1.0 - 1.0 / runs, n - 1))
    return float(np.mean(x) + t * np.std(x, ddof=1) * math.sqrt(1.0 + 1.0 / n))


def load_points(dirs: list[Path]) -> list[Point]:
    """The points of `stewart-hil timing` runs (their points.json), in order."""
    names = {f.name for f in Point.__dataclass_fields__.values() if f.init}
    out = []
    for d in dirs:
        f = d / "points.json" if d.is_dir() else d
        if not f.is_file():
            raise RigError(f"{f}: no points.json (the output directory of stewart-hil timing)")
        for raw in json.loads(f.read_text()):
            out.append(Point(**{k: v for k, v in raw.items() if k in names}))
    return out


def false_alarm_report(points: list[Point], k: float = K_P99) -> str:
    """How often each check failed over repeated healthy runs, and the bounds that the runs'
    spread gives for one false alarm in FALSE_ALARM_RUNS (docs/timing.md, "False alarms")."""
    ran = [p for p in points if not p.refused]
    lines = [f"{len(points)} points, {len(points) - len(ran)} did not run:"]
    for p in points:
        if p.refused:
            lines.append(f"  {p.name}: {p.refused}")
    if len(ran) < 3:
        return "\n".join(lines + ["too few points for a spread"])
    fails: dict[str, int] = {}
    for p in ran:
        for v in evaluate(p, k):
            fails[v.check] = fails.get(v.check, 0) + (not v.ok)
    lines.append(f"checks failed, of {len(ran)} runs (K_P99 = {k:g}):")
    lines += [f"  {n} x {check}" for check, n in fails.items()]
    ratio = np.array([p.ctl_p99_us / p.cyc_p99_us for p in ran])
    log_r = np.log(ratio)
    k_bound = math.exp(prediction_bound(log_r))
    lines.append(
        f"p99 ratio: min {ratio.min():.2f}, median {np.median(ratio):.2f}, max {ratio.max():.2f};"
        f" log mean {log_r.mean():.3f}, sd {log_r.std(ddof=1):.3f}; 1-in-{FALSE_ALARM_RUNS} "
        f"bound (log-normal, prediction): {k_bound:.2f}"
    )
    z = np.array([wake_z(p) for p in ran])
    wake = np.array([p.ctl_wake_late_fraction for p in ran])
    base = np.array([p.cyc_late_fraction for p in ran])
    lines.append(
        f"late wake-ups: controller max {100 * wake.max():.2f} %, cyclictest max "
        f"{100 * base.max():.2f} %; z mean {z.mean():.2f}, sd {z.std(ddof=1):.2f}, max "
        f"{z.max():.2f}; 1-in-{FALSE_ALARM_RUNS} bound (normal, prediction): "
        f"{prediction_bound(z):.2f} (the check's: 3)"
    )
    missed = np.array([p.missed_fraction for p in ran])
    lines.append(
        f"missed incl. skipped (reported): median {100 * np.median(missed):.2f} %, max "
        f"{100 * missed.max():.2f} %; overruns median {np.median([p.overruns for p in ran]):.0f},"
        f" max {max(p.overruns for p in ran)}"
    )
    return "\n".join(lines)


def timing_config(rate_hz: float, fd: bool, out: Path, priority: int = PRIORITY) -> Path:
    """config/rig.toml for a timing run: the rate; the observer at omega T <= 1; the supervisor
    tolerant of missing TPDOs and the drives' SYNC/RPDO watchdogs off (a timing run measures,
    its end must not be a reaction; the heartbeats stay); in the TCG guest the plant's substeps
    at 1 ms, near contacts too (the default 0.1 ms there cannot keep up, docs/benchmarks.md).
    The TPDO deadline is half a period (drive_response_s = T/2 minus the worst-case bus time of
    SYNC and six TPDO1, at least the data sheet's 0.25 ms). `priority` is the controller's
    SCHED_FIFO priority (the baseline's traffic source runs below it)."""
    T = 1.0 / rate_hz
    b = busload(_busload_args(rate_hz, fd))
    bus_s = (b["sync_us"] + 6 * b["tpdo1_us"]) * 1e-6
    values = {
        "rate_hz": repr(float(rate_hz)),
        "observer_omega_rad_s": repr(float(min(200.0, rate_hz))),
        "disturbance_observer_omega_rad_s": "0.0",  # below omega_o at every rate; timing only
        "drive_response_s": repr(max(T / 2 - bus_s, 0.00025)),
        "missing_tpdo_cycles": "100000",
        "implausible_position_cycles": "100000",
        # The drives' SYNC and RPDO watchdogs off for the same reason: in the TCG guest a
        # freeze of 60 ms (3 periods at 50 Hz) happens, and a quick stop from it turned 2 of
        # 12 baseline sessions into a reaction and a safe stop that did not finish in time.
        "sync_timeout_periods": "0",
        "rpdo_timeout_periods": "0",
        # Enable and safe stop each within 10 s, not 1 s: with stress-ng on the host the guest's
        # plant once acknowledged the enable sequence later than 50 cycles (1 of 6 points).
        "enable_timeout_s": "10.0",
        "stop_timeout_s": "10.0",
        "cpu": "-1",
        "fifo_priority": str(priority),
    }
    if in_guest():
        values["substep_s"] = "1.0e-3"
        values["contact_substep_s"] = "1.0e-3"
    if fd:
        values["kind"] = '"fd"'
        values["data_bitrate_bps"] = "5000000"
    try:
        return write_rig_variant(out, values)
    except ValueError as e:
        raise RigError(str(e)) from e


def _busload_args(rate_hz: float, fd: bool) -> list[str]:
    a = ["--rate", repr(float(rate_hz))]
    return a + (["--fd", "--data-bitrate", "5000000"] if fd else [])


def _cpus() -> tuple[int, int]:
    """(controller CPU, plant CPU): the last CPU for the controller, the first for the plant."""
    n = os.cpu_count() or 1
    return (n - 1, 0) if n > 1 else (0, 0)


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else 0.0


def _observed_load(fr: canlog.Frames, c: canlog.Cycles, b: dict) -> float:
    """Bit time on the bus between the first and the last SYNC, per-frame worst case of the
    calculator by kind, over that time [%]."""
    if c.sync_ts_ns.size < 2:
        return 0.0
    t0, t1 = int(c.sync_ts_ns[0]), int(c.sync_ts_ns[-1])
    us = {"sync": b["sync_us"], "rpdo1": b["rpdo1_us"], "tpdo1": b["tpdo1_us"]}
    us |= {"tpdo2": b["tpdo2_us"], "heartbeat": b["heartbeat_us"]}
    other_us = OTHER_FRAME_BITS * 1e6 / b["nominal_bps"]
    busy = 0.0
    for i in range(fr.n):
        if t0 <= fr.ts_ns[i] < t1:
            busy += us.get(canlog.decode(fr, i)[0], other_us)
    return 100.0 * busy * 1e3 / (t1 - t0)


# The baseline's traffic source runs one below the controller's priority: it preempts what the
# measured controller preempts (plant, bridge, logger when they share its CPU), and cyclictest
# (at the controller's priority) preempts it.
TRAFFIC_PRIORITY = PRIORITY - 1
BASELINES = ("traffic", "idle")
PHASES = ("before", "run", "after")
# The rig's processes whose CPU time is compared between the phases (docs/timing.md).
PROCESSES = ("controller", "plant", "bridge", "logger")


def _cpu_s(pid: int) -> float:
    """User + system CPU time of process `pid` so far, all threads [s] (/proc/PID/stat)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _Session:
    """One rig session of a timing point, in its own directory: lcm-logger, stewart-can2lcm and
    a fresh stewart-plant (realtime, on the plant's CPU); a controller is added by the caller.
    A fresh plant per session: after a safe stop the drives are disabled and the platform has
    fallen onto its rest pads (docs/plant.md), which is not where the next controller starts."""

    def __init__(self, d: Path, cfg: Path, plant_cpu: int) -> None:
        self.d = d
        d.mkdir(parents=True, exist_ok=True)
        self.log = d / "timing.lcmlog"
        self.procs: dict[str, subprocess.Popen] = {}
        self.window_ns = (0, 0)  # CLOCK_REALTIME ns of the measurement window
        self.cpu_s: dict[str, float] = {}  # each process's CPU time within the window [s]
        self._cpu0: dict[str, float] = {}
        self.procs["logger"] = start_logger(self.log, LCM_URL)
        self.procs["bridge"] = start_bridge(d, LCM_URL)
        plant_err = d / "plant.log"
        plant_cmd = ["taskset", "-c", str(plant_cpu), str(binary("stewart-plant"))]
        plant_cmd += ["--can", IFACE, "--config", str(cfg), "--clock", "realtime"]
        self.procs["plant"] = subprocess.Popen(
            plant_cmd, stdout=(d / "plant.json").open("w"), stderr=plant_err.open("w")
        )
        _wait_for(plant_err, "6 drives on", self.procs["plant"], "stewart-plant", 30.0)

    def start_controller(self, cfg: Path, cpu: int, duration_s: float) -> subprocess.Popen:
        """stewart-controller holding the platform with the wall clock on `cpu`, telemetry on
        LCM; `duration_s` 0 runs until SIGINT (then a safe stop)."""
        cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        cmd += ["--clock", "realtime", "--trajectory", "hold", "--duration", repr(duration_s)]
        cmd += ["--cpu", str(cpu), "--lcm", LCM_URL, "--csv", str(self.d / "controller.csv")]
        cmd += ["--fault-record", str(self.d / "fault-record.csv")]
        p = subprocess.Popen(
            cmd,
            stdout=(self.d / "controller.json").open("w"),
            stderr=(self.d / "controller.log").open("w"),
        )
        self.procs["controller"] = p
        return p

    def wait_running(self, timeout_s: float) -> None:
        """Until the controller holds the platform (its 'enabling -> running' line)."""
        p = self.procs["controller"]
        _wait_for(self.d / "controller.log", "-> running", p, "stewart-controller", timeout_s)

    def check_traffic(self) -> None:
        """The traffic source must still be cycling (not stopped, failed or gone) when the
        baseline's window closes; how it stops afterwards does not touch the baseline."""
        p = self.procs["controller"]
        text = (self.d / "controller.log").read_text(errors="replace")
        if p.poll() is not None or "-> stopped" in text or "-> failed" in text:
            raise RigError(f"the baseline's traffic source stopped during the baseline: {text}")

    def open_window(self) -> None:
        self._cpu0 = {k: _cpu_s(p.pid) for k, p in self.procs.items() if k in PROCESSES}
        self.window_ns = (time.time_ns(), 0)

    def close_window(self) -> None:
        self.window_ns = (self.window_ns[0], time.time_ns())
        for k, p in self.procs.items():
            if k in self._cpu0:
                self.cpu_s[k] = _cpu_s(p.pid) - self._cpu0[k]

    def stop(self) -> None:
        """The controller (safe stop), the plant, the bridge, then the logger once it is quiet."""
        for k in ("controller", "stall", "plant", "bridge"):
            if k in self.procs:
                _stop(self.procs[k], timeout_s=30.0)
        _settle(self.log, quiet_s=1.0)
        _stop(self.procs["logger"])

    def kill(self) -> None:
        for p in self.procs.values():
            _stop(p)

    def frames_per_s(self) -> float:
        """Frames on the bus within the window, per second (the bridge's kernel timestamps)."""
        t0, t1 = self.window_ns
        if t1 <= t0:
            return 0.0
        fr = report.read_log(self.log).frames
        if fr is None:
            return 0.0
        n = int(np.count_nonzero((fr.ts_ns >= t0) & (fr.ts_ns < t1)))
        return n * 1e9 / (t1 - t0)


def run_point(
    rate_hz: float,
    load: bool,
    fd: bool,
    duration_s: float,
    out: Path,
    stall_every: int = 0,
    repeat: int = 0,
    baseline: str = "traffic",
    plot: bool = True,
) -> Point:
    """Measures one point (see the module's docstring) in three sessions: the baseline's first
    half, the controller's run, the baseline's second half. With `baseline` "traffic" each
    half has the rig's traffic: the same controller binary and rig file at TRAFFIC_PRIORITY
    on the controller's CPU holds the platform (the plant answers, bridge and logger record)
    while cyclictest at the controller's priority measures on that CPU; "idle" is the
    environment without a master (the plant waits, no frame moves), for comparison.
    `stall_every` > 0 adds the negative control to the run: stewart-stall spins 1.5 periods
    on the controller's CPU every that many periods plus 0.37 of one, so that the stall's phase
    sweeps the controller's period (a fixed phase could always end a stall just after a
    deadline and hide it in a short latency). `plot`: also histograms.png."""
    if baseline not in BASELINES:
        raise RigError(f"baseline must be one of {', '.join(BASELINES)}, got {baseline!r}")
    env = "TCG guest" if in_guest() else "native"
    pt = Point(env, rate_hz, load, fd, stalled=stall_every > 0, repeat=repeat, baseline=baseline)
    d = out / pt.name
    d.mkdir(parents=True, exist_ok=True)
    pt.out = str(d)
    b = busload(_busload_args(rate_hz, fd))
    pt.bus_load_worst_percent = b["load_percent"]
    if not b["fits"]:
        pt.refused = (
            f"refused by the bus budget: load {b['load_percent']:.1f} % over the "
            f"{b['ceiling_percent']:.0f} % ceiling"
        )
        return pt
    needed = ["cyclictest", "taskset"] + (["stress-ng"] if load else [])
    missing = [tool for tool in needed if shutil.which(tool) is None]
    if missing:
        raise RigError(f"{', '.join(missing)} not found (./hil setup installs rt-tests, stress-ng)")
    cfg = timing_config(rate_hz, fd, d)
    traffic_cfg = timing_config(rate_hz, fd, d / "traffic", priority=TRAFFIC_PRIORITY)
    ctl_cpu, plant_cpu = _cpus()
    T_us = int(round(1e6 / rate_hz))
    loops = int(duration_s * rate_hz)
    # Boot (NMT reset, about 20 SDO exchanges per drive) and the enable sequence in the guest.
    boot_s = 60.0
    halves: list[cyclictest.LatencyBaseline] = []
    hog = None
    rc = -1
    try:
        if load:
            # One CPU hog per CPU at normal priority: it competes with everything but the
            # SCHED_FIFO threads (controller, cyclictest).
            hog = subprocess.Popen(
                ["stress-ng", "--cpu", str(os.cpu_count() or 1), "--timeout", "900"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        for phase in PHASES:
            s = _Session(d / phase, cfg, plant_cpu)
            try:
                if phase == "run":
                    rc = _measured_run(s, pt, cfg, ctl_cpu, T_us, duration_s, stall_every, boot_s)
                else:
                    if baseline == "traffic":
                        s.start_controller(traffic_cfg, ctl_cpu, 0.0)
                        s.wait_running(boot_s)
                    s.open_window()
                    halves.append(_cyclictest(T_us, (loops + 1) // 2, ctl_cpu))
                    s.close_window()
                    if baseline == "traffic":
                        s.check_traffic()
                s.stop()
            finally:
                s.kill()
            _phase_figures(pt, phase, s)
            if phase == "run" and rc != 0:
                break
    finally:
        if hog is not None:
            os.killpg(hog.pid, signal.SIGKILL)
            hog.wait()
    run_dir = d / "run"
    text = (run_dir / "controller.json").read_text().strip()
    if rc != 0 or not text:
        raise RigError(
            f"stewart-controller failed ({rc}) at {pt.name}: "
            f"{(run_dir / 'controller.log').read_text()[-1500:]}"
        )
    base = cyclictest.pool(*halves)
    (d / "cyclictest.txt").write_text(base.text)
    js = json.loads(text)
    bridged = json.loads((run_dir / "can2lcm.json").read_text())
    plant_js = json.loads((run_dir / "plant.json").read_text() or "{}")
    _fill(pt, js, bridged, plant_js, base, run_dir / "timing.lcmlog", b)
    if plot:  # matplotlib's import alone takes about a minute in the TCG guest
        _plot(pt, base, d / "histograms.png")
    (d / "point.json").write_text(json.dumps(_public(pt), indent=2) + "\n")
    return pt


def _measured_run(
    s: _Session,
    pt: Point,
    cfg: Path,
    cpu: int,
    T_us: int,
    duration_s: float,
    stall_every: int,
    boot_s: float,
) -> int:
    """The controller's run in session `s`: SCHED_FIFO PRIORITY on `cpu` for `duration_s`,
    with the negative control's stall if asked; its window is from 'running' to 1 s before the
    end of the run (the processes' CPU time is read while all of them are alive)."""
    if stall_every:
        s.procs["stall"] = subprocess.Popen(
            [str(binary("stewart-stall")), "--cpu", str(cpu)]
            + ["--priority", str(STALL_PRIORITY), "--period-us", str(T_us)]
            + ["--stall-us", str(int(1.5 * T_us)), "--every", str(stall_every)]
            + ["--offset-us", str(int(0.37 * T_us))],
            stdout=(s.d / "stall.json").open("w"),
            stderr=(s.d / "stall.log").open("w"),
        )
    ctl = s.start_controller(cfg, cpu, duration_s)
    timeout_s = boot_s + 4 * duration_s
    t_end = time.monotonic() + timeout_s
    s.wait_running(boot_s)
    s.open_window()
    # The run lasts duration_s of plant time from release; close the window before its end.
    time.sleep(max(duration_s - 1.0, 0.0))
    s.close_window()
    try:
        return ctl.wait(timeout=max(t_end - time.monotonic(), 1.0))
    except subprocess.TimeoutExpired:
        _stop(ctl, timeout_s=30.0)  # SIGINT (safe stop), SIGKILL after 30 s
        raise RigError(
            f"stewart-controller did not finish within {timeout_s:.0f} s at {pt.name}"
        ) from None


def _phase_figures(pt: Point, phase: str, s: _Session) -> None:
    """The session's frame rate and CPU times into the point (docs/timing.md compares them)."""
    pt.frames_per_s[phase] = s.frames_per_s()
    t0, t1 = s.window_ns
    wall_s = (t1 - t0) / 1e9 if t1 > t0 else float("nan")
    pt.cpu_percent[phase] = {k: 100.0 * v / wall_s for k, v in s.cpu_s.items()}


def _cyclictest(interval_us: int, loops: int, cpu: int) -> cyclictest.LatencyBaseline:
    try:
        return cyclictest.measure(interval_us, loops, PRIORITY, cpu)
    except (RuntimeError, subprocess.TimeoutExpired) as e:
        raise RigError(f"cyclictest baseline: {e}") from e


def _fill(
    pt: Point,
    js: dict,
    bridged: dict,
    plant_js: dict,
    base: cyclictest.LatencyBaseline,
    log: Path,
    b: dict,
) -> None:
    s = report.read_log(log)
    T_us = pt.period_us
    cyc = s.state >= report.RUN_STATES.index("enabling")
    wake = s.wakeup_ns[cyc] / 1e3
    pt.cycles = int(wake.size)
    pt.cyc_p50_us, pt.cyc_p99_us, pt.cyc_p999_us = base.p50_us, base.p99_us, base.p999_us
    pt.cyc_late_fraction = base.fraction_above(T_us / 2)
    pt.ctl_p50_us, pt.ctl_p99_us, pt.ctl_p999_us = (_pct(wake, q) for q in (50, 99, 99.9))
    pt.ctl_wake_late_fraction = float(np.mean(wake > T_us / 2)) if wake.size else 0.0
    pt.late_cycle_fraction = js["late_cycle_fraction"]
    # The grid periods in order: the periods skipped before each executed cycle (missed), then
    # the cycle itself (missed if woken > T/2 late).
    skipped = np.diff(s.overruns[cyc], prepend=s.overruns[cyc][:1]) if wake.size else wake
    seq: list[int] = []
    for k, late in zip(np.maximum(skipped, 0).astype(int), wake > T_us / 2, strict=True):
        seq += [1] * int(k) + [int(late)]
    grid = len(seq)
    pt.grid_periods = grid
    pt.missed_fraction = float(sum(seq)) / grid if grid else 0.0
    pt.miss_factor = miss_factor(np.array(seq, dtype=int))
    pt.wake_miss_factor = miss_factor((wake > T_us / 2).astype(int))
    pt.longest_late_run = js["longest_late_run"]
    pt.overruns = js["overruns"]
    pt.period_mean_ms = js["period_mean_s"] * 1e3
    pt.period_std_us = js["period_std_s"] * 1e6
    pt.exec_mean_us = js["exec_mean_s"] * 1e6
    pt.exec_std_us = js["exec_std_s"] * 1e6
    comp = s.compute_ns[cyc] / 1e3
    pt.compute_p50_us, pt.compute_p99_us = _pct(comp, 50), _pct(comp, 99)
    pt.reaction = js.get("cause", "") if js.get("reaction") else ""
    pt.kernel_drops = js["kernel_drops"] + plant_js.get("kernel_drops", 0)
    pt.kernel_drops += bridged["kernel_drops"]
    pt.bridge_own_drops = bridged["own_drops"]
    pt.wake_us = [float(x) for x in wake]
    if s.frames is not None:
        c = canlog.cycles(s.frames)
        bus = canlog.bus_summary(s.frames, c)
        pt.sync_jitter_std_us = bus["sync_jitter_std_us"]
        pt.sync_jitter_p01_us = bus["sync_jitter_p01_us"]
        pt.sync_jitter_p99_us = bus["sync_jitter_p99_us"]
        pt.sync_closer_than_half = bus["sync_closer_than_half_period"]
        pt.tpdo_p50_us = bus["tpdo_last_after_sync_p50_us"]
        pt.tpdo_p99_us = bus["tpdo_last_after_sync_p99_us"]
        pt.frames_missing_from_log = bus["frames_missing_from_log"]
        pt.bus_load_observed_percent = _observed_load(s.frames, c, b)
        pt.jitter_us = [float(x) for x in (c.interval_ns - c.period_s * 1e9) / 1e3]


def _first_error(text: str) -> str:
    """The first 'error:' line of a process's stderr, shortened for a table cell."""
    for line in text.splitlines():
        if "error:" in line and "failed (" not in line:
            return line.split("error:", 1)[1].strip()[:90]
    return text.splitlines()[0][:90] if text else "?"


def _public(pt: Point) -> dict:
    d = asdict(pt)
    d.pop("wake_us")
    d.pop("jitter_us")
    return d


def _plot(pt: Point, base: cyclictest.LatencyBaseline, path: Path) -> None:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    hi = max(pt.ctl_p999_us, pt.cyc_p999_us, 1.0) * 1.5
    bins = np.linspace(0, hi, 80)
    ax[0].hist(np.clip(pt.wake_us, 0, hi), bins=bins, alpha=0.6, label="stewart-controller")
    keep = base.buckets_us <= hi
    ax[0].hist(
        np.clip(base.buckets_us[keep], 0, hi),
        bins=bins,
        weights=base.counts[keep],
        alpha=0.6,
        label="cyclictest (same CPU, interval, priority)",
    )
    ax[0].set_yscale("log")
    ax[0].set_xlabel("wake-up latency [us] (clipped at 1.5 x the larger p99.9)")
    ax[0].legend(fontsize=7)
    ax[1].hist(pt.jitter_us, bins=80)
    ax[1].set_yscale("log")
    ax[1].set_xlabel(f"SYNC interval - {pt.period_us:g} us [us] (kernel timestamps)")
    fig.suptitle(f"{pt.env}, {pt.name}: {pt.cycles} cycles")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


HEADER = (
    "| env | rate | load | bus | cycles | wake-up p50 / p99 / p99.9 [us]: controller | "
    "cyclictest | p99 ratio | SYNC jitter std / p1 / p99 [us] | TPDO after SYNC p50 / p99 [us]"
    " | compute p50 / p99 [us] | late wake-ups (cyclictest > T/2) | missed incl. skipped |"
    " late incl. TPDO |"
    " longest late run | overruns | bus load worst / observed | drops |"
)


def table_row(pt: Point) -> str:
    bus = "FD 1/5M" if pt.fd else "classic 1M"
    head = f"| {pt.env} | {pt.rate_hz:g} Hz | {'stress-ng' if pt.load else '-'} | {bus} |"
    if pt.refused:
        return head + f" {pt.refused} |" + " |" * 13
    ratio = pt.ctl_p99_us / pt.cyc_p99_us if pt.cyc_p99_us else float("inf")
    return (
        f"{head} {pt.cycles} | {pt.ctl_p50_us:.0f} / {pt.ctl_p99_us:.0f} / {pt.ctl_p999_us:.0f}"
        f" | {pt.cyc_p50_us:.0f} / {pt.cyc_p99_us:.0f} / {pt.cyc_p999_us:.0f} | {ratio:.2f} |"
        f" {pt.sync_jitter_std_us:.0f} / {pt.sync_jitter_p01_us:.0f} / "
        f"{pt.sync_jitter_p99_us:.0f} | {pt.tpdo_p50_us:.0f} / {pt.tpdo_p99_us:.0f} |"
        f" {pt.compute_p50_us:.0f} / {pt.compute_p99_us:.0f} |"
        f" {100 * pt.ctl_wake_late_fraction:.2f} % ({100 * pt.cyc_late_fraction:.2f} %) |"
        f" {100 * pt.missed_fraction:.2f} % |"
        f" {100 * pt.late_cycle_fraction:.2f} % |"
        f" {pt.longest_late_run} | {pt.overruns} |"
        f" {pt.bus_load_worst_percent:.1f} % / {pt.bus_load_observed_percent:.1f} % |"
        f" {pt.kernel_drops + pt.bridge_own_drops} |"
    )


ENV_HEADER = (
    "| point | baseline | frames/s before / run / after | CPU % before / run / after: "
    "controller | plant | bridge | logger |"
)


def env_row(pt: Point) -> str:
    """Frame rate and the processes' CPU time per phase: the baseline's environment next to
    the run's (the controller's column before and after is the traffic source's)."""

    def three(get: object) -> str:
        return " / ".join(get(ph) for ph in PHASES)  # type: ignore[operator]

    def fps(ph: str) -> str:
        return f"{pt.frames_per_s[ph]:.0f}" if ph in pt.frames_per_s else "-"

    def cpu(name: str) -> str:
        def one(ph: str) -> str:
            v = pt.cpu_percent.get(ph, {}).get(name)
            return "-" if v is None or math.isnan(v) else f"{v:.1f}"

        return three(one)

    cols = " | ".join(cpu(k) for k in PROCESSES)
    return f"| {pt.name} | {pt.baseline} | {three(fps)} | {cols} |"


def env_table(points: list[Point]) -> str:
    sep = "|---" * (ENV_HEADER.count("|") - 1) + "|"
    return "\n".join([ENV_HEADER, sep, *(env_row(p) for p in points)])


def table(points: list[Point]) -> str:
    sep = "|---" * (HEADER.count("|") - 1) + "|"
    return "\n".join([HEADER, sep, *(table_row(p) for p in points)])


def run_timing(
    rates: list[float],
    load: bool = False,
    fd: bool = False,
    duration_s: float = 10.0,
    out: Path | None = None,
    repeat: int = 1,
    stall_every: int = 0,
    baseline: str = "traffic",
) -> int:
    """Every rate without load (and with stress-ng if `load`); here where vcan0 exists, else in
    the test guest. Writes results/timing/<time>/timing.md, points.json and the histograms."""
    out = (out or RESULTS_DIR / "timing" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if not Path(f"/sys/class/net/{IFACE}").exists():
        from stewart_hil.rig.vm import run_in_vm

        print("stewart-hil timing: no vcan0 here; measuring in the test guest (TCG)")
        cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", sys.executable, "-m", "stewart_hil.cli"]
        cmd += ["timing", "--rates", ",".join(f"{r:g}" for r in rates)]
        cmd += ["--duration", repr(duration_s), "--out", str(out)]
        cmd += (["--load"] if load else []) + (["--fd"] if fd else [])
        cmd += ["--repeat", str(repeat), "--stall-every", str(stall_every)]
        cmd += ["--baseline", baseline]
        return run_in_vm(cmd, rwdirs=[out])
    use_mpl_config_dir()
    points = []
    for rate in rates:
        for loaded in (False, True) if load else (False,):
            for r in range(1, repeat + 1):
                what = f"{rate:g} Hz{' under stress-ng' if loaded else ''}"
                print(f"stewart-hil timing: {what} ({r} of {repeat})", flush=True)
                try:
                    pt = run_point(
                        rate,
                        loaded,
                        fd,
                        duration_s,
                        out,
                        stall_every,
                        r if repeat > 1 else 0,
                        baseline,
                    )
                except RigError as e:
                    # A point the environment cannot hold (e.g. the guest at 500 Hz under
                    # load: the drives never enable) is a row of the table, not the end of it.
                    env = "TCG guest" if in_guest() else "native"
                    pt = Point(env, rate, loaded, fd, stall_every > 0, r if repeat > 1 else 0)
                    pt.baseline = baseline
                    pt.refused = f"failed: {_first_error(str(e))}"
                    print(f"stewart-hil timing: {e}", file=sys.stderr, flush=True)
                points.append(pt)
                print(table_row(pt), flush=True)
                if not pt.refused:
                    print(env_row(pt), flush=True)
                for v in [] if pt.refused else evaluate(pt):
                    print(f"  {'ok  ' if v.ok else 'FAIL'} {v.check}: {v.detail}", flush=True)
    kernel = Path("/proc/sys/kernel/osrelease").read_text().strip()
    md = [
        "# Timing",
        "",
        f"`stewart-hil timing --rates {','.join(f'{r:g}' for r in rates)}"
        f"{' --load' if load else ''}{' --fd' if fd else ''} --duration {duration_s:g}"
        f"{f' --repeat {repeat}' if repeat > 1 else ''}"
        f"{f' --stall-every {stall_every}' if stall_every else ''}"
        f"{f' --baseline {baseline}' if baseline != 'traffic' else ''}`, "
        f"{time.strftime('%Y-%m-%d')}, kernel {kernel}"
        f", {os.cpu_count()} CPUs; controller on CPU {_cpus()[0]}, plant on CPU {_cpus()[1]}.",
        "",
        table(points),
        "",
        "The environment of each phase (baseline before, the controller's run, baseline after):",
        "",
        env_table([p for p in points if not p.refused]),
        "",
        *[f"![{p.name}]({p.name}/histograms.png)" for p in points if not p.refused],
        "",
    ]
    (out / "timing.md").write_text("\n".join(md))
    (out / "points.json").write_text(json.dumps([_public(p) for p in points], indent=2) + "\n")
    where = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    print(f"wrote {where}/timing.md, points.json and the histograms")
    return 0
