"""`stewart-hil timing`: the rig's timing points, run in sessions next to cyclictest
(docs/timing.md): a point's rig file, the sessions' processes, the measured run, the plots."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from stewart_hil.experiments import cyclictest, procview
from stewart_hil.experiments.busload import busload
from stewart_hil.logs import canlog, report
from stewart_hil.paths import (
    RESULTS_DIR,
    ROOT,
    bin_dir,
    binary,
    require,
    use_mpl_config_dir,
    within,
    write_rig_variant,
)
from stewart_hil.rig.guest import in_guest
from stewart_hil.rig.processes import (
    IFACE,
    LCM_URL,
    RigError,
    _settle,
    _stop,
    _wait_for,
    start_bridge,
    start_logger,
)

from .timing import (
    BASELINES,
    INJECTIONS,
    OTHER_FRAME_BITS,
    PHASES,
    PRIORITY,
    PROCESSES,
    STALL_PRIORITY,
    TRAFFIC_PRIORITY,
    Point,
    _pct,
    current_profile,
    env_row,
    env_table,
    evaluate,
    miss_factor,
    periodic_excess,
    table,
    table_row,
)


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

    def start_controller(
        self, cfg: Path, cpu: int, duration_s: float, inject: str = ""
    ) -> subprocess.Popen:
        """stewart-controller holding the platform with the wall clock on `cpu`, telemetry on
        LCM; `duration_s` 0 runs until SIGINT (then a safe stop). `inject`: one of INJECTIONS,
        preloaded from tests/timing's shim (the shipped binary is unchanged)."""
        cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        cmd += ["--clock", "realtime", "--trajectory", "hold", "--duration", repr(duration_s)]
        cmd += ["--cpu", str(cpu), "--lcm", LCM_URL, "--csv", str(self.d / "controller.csv")]
        cmd += ["--fault-record", str(self.d / "fault-record.csv")]
        env = None
        if inject:
            env = dict(os.environ, LD_PRELOAD=str(procview.regress_shim()), STEWART_REGRESS=inject)
        p = subprocess.Popen(
            cmd,
            stdout=(self.d / "controller.json").open("w"),
            stderr=(self.d / "controller.log").open("w"),
            env=env,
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
        self._cpu0 = {k: procview.cpu_s(p.pid) for k, p in self.procs.items() if k in PROCESSES}
        self.window_ns = (time.time_ns(), 0)

    def close_window(self) -> None:
        self.window_ns = (self.window_ns[0], time.time_ns())
        for k, p in self.procs.items():
            if k in self._cpu0:
                self.cpu_s[k] = procview.cpu_s(p.pid) - self._cpu0[k]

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
    inject: str = "",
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
    deadline and hide it in a short latency). `plot`: also histograms.png. `inject`: one of
    INJECTIONS, the test-only regression preloaded into the measured controller (not into the
    traffic source), to measure what the checks catch (docs/timing.md)."""
    if baseline not in BASELINES:
        raise RigError(f"baseline must be one of {', '.join(BASELINES)}, got {baseline!r}")
    if inject and inject not in INJECTIONS:
        raise RigError(f"inject must be one of {', '.join(INJECTIONS)}, got {inject!r}")
    env = "TCG guest" if in_guest() else "native"
    pt = Point(env, rate_hz, load, fd, stalled=stall_every > 0, repeat=repeat, baseline=baseline)
    pt.inject = inject
    pt.profile = current_profile().name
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
                    rc = _measured_run(
                        s, pt, cfg, ctl_cpu, T_us, duration_s, stall_every, boot_s, inject
                    )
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
    inject: str = "",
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
    ctl = s.start_controller(cfg, cpu, duration_s, inject)
    timeout_s = boot_s + 4 * duration_s
    t_end = time.monotonic() + timeout_s
    s.wait_running(boot_s)
    pt.ctl_sched = procview.thread_sched(ctl.pid)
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
    periodic = periodic_excess(wake)
    pt.periodic_z, pt.periodic_period, pt.periodic_phase, pt.periodic_excess_us = periodic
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


def run_timing(
    rates: list[float],
    load: bool = False,
    fd: bool = False,
    duration_s: float = 10.0,
    out: Path | None = None,
    repeat: int = 1,
    stall_every: int = 0,
    baseline: str = "traffic",
    injects: list[str] | None = None,
) -> int:
    """Every rate without load (and with stress-ng if `load`); here where vcan0 exists, else in
    the test guest. Writes results/timing/<time>/timing.md, points.json and the histograms.
    `injects`: per repetition one point each of these ("" the healthy controller, else one of
    INJECTIONS), interleaved so that a change of the host touches all of them alike."""
    injects = injects or [""]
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
        cmd += ["--inject", ",".join(i or "none" for i in injects)]
        # A point takes about 100 s in the guest (three sessions, each booting a controller);
        # 300 s each, and the guest's boot, before the run is taken for hung.
        n_points = len(rates) * (2 if load else 1) * repeat * len(injects)
        return run_in_vm(cmd, rwdirs=[out], timeout_s=600.0 + 300.0 * n_points)
    use_mpl_config_dir()
    points = []
    for rate in rates:
        for loaded in (False, True) if load else (False,):
            for r, inject in ((r, i) for r in range(1, repeat + 1) for i in injects):
                what = f"{rate:g} Hz{' under stress-ng' if loaded else ''}"
                what += f", {inject} injected" if inject else ""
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
                        inject=inject,
                    )
                except RigError as e:
                    # A point the environment cannot hold (e.g. the guest at 500 Hz under
                    # load: the drives never enable) is a row of the table, not the end of it.
                    env = "TCG guest" if in_guest() else "native"
                    pt = Point(env, rate, loaded, fd, stall_every > 0, r if repeat > 1 else 0)
                    pt.baseline = baseline
                    pt.inject = inject
                    pt.refused = f"failed: {_first_error(str(e))}"
                    print(f"stewart-hil timing: {e}", file=sys.stderr, flush=True)
                points.append(pt)
                # After every point: a run stopped part way keeps what it measured.
                (out / "points.json").write_text(
                    json.dumps([_public(p) for p in points], indent=2) + "\n"
                )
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
        f"{f' --baseline {baseline}' if baseline != 'traffic' else ''}"
        f"{' --inject ' + ','.join(i or 'none' for i in injects) if injects != [''] else ''}`, "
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
    where = within(out, ROOT)
    print(f"wrote {where}/timing.md, points.json and the histograms")
    return 0
