"""`stewart-hil run` (and `./hil demo`): the rig end to end on vcan.

Starts lcm-logger, stewart-can2lcm (every frame of the bus on CAN_RAW), stewart-plant and
stewart-controller on vcan0 (inside the QEMU test guest when this machine has no vcan), runs the
trajectory, stops everything (the controller first brings the drives to a safe stop), then
prints the summary that `stewart-hil report` computes from the run's log and writes the log,
CSV, summary and plots under results/run/<time>/.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from stewart_hil.logs import report
from stewart_hil.paths import (
    RESULTS_DIR,
    ROOT,
    bin_dir,
    binary,
    rig_settings,
    use_mpl_config_dir,
    within,
    write_rig_variant,
)
from stewart_hil.rig import progress
from stewart_hil.viz.live import DRAIN_S

from .guest import GUEST_LOCKSTEP, in_guest, lockstep_pace_args
from .processes import (
    IFACE,
    LCM_URL,
    PLANT_IFACE,
    RigError,
    _settle,
    _start_plant,
    _stop,
    start_bridge,
    start_faultbridge,
    start_live,
    start_logger,
)

RUN_LOGS = "logs"  # the processes' own output in a run folder (run_logs)
# The run folder's results besides the log and the plots (summary.json's `files`).
RUN_FILES = {
    "controller_csv": "controller.csv",
    "fault_record": "fault-record.csv",
    "processes": RUN_LOGS,
    "rig_file": "guest-lockstep/rig.toml",
}
REPORT_ENV = "STEWART_HIL_REPORT"  # "host": the guest's run leaves the report to the host


@dataclass
class RunOptions:
    trajectory: str = "circle"
    outer_loop: str | None = None  # lqr or pd; None: the rig file's control.outer_loop
    duration_s: float = 4.0
    clock: str = "auto"  # auto: realtime with native vcan, lockstep in the TCG guest
    rate_hz: float | None = None
    config: Path | None = None
    scenario: Path | None = None
    faults: Path | None = None
    out: Path | None = None
    animate_s: float | None = None  # render the first S seconds of the platform (report)
    # The report's PNGs. Off, the run writes the same summary, log and CSV: matplotlib's import
    # and rendering are most of a short run's report in the TCG guest (docs/benchmarks.md).
    plots: bool = True
    # The CAN interface to run on, here (no guest, no namespace); None: the rig's own vcan0.
    can: str | None = None
    # "plant": stewart-plant emulates the drives; "external": drives the rig does not start
    # (real ones, or any other process on `can`).
    drives: str = "plant"
    configure_only: bool = False  # stewart-controller --configure-only, nothing else
    # Serve the run to Foxglove on ws://127.0.0.1:PORT while it runs (stewart-hil live); None: no.
    live_port: int | None = None
    live_wait: bool = False  # start the rig only once a client has subscribed to /tf


def run_logs(out: Path) -> Path:
    """The run folder's `logs/`: each process's stderr (NAME.log) and JSON summary (NAME.json),
    beside the results a user opens first (summary, plots, log, CSV)."""
    logs = out / RUN_LOGS
    logs.mkdir(parents=True, exist_ok=True)
    return logs


def _drop_empty(logs: Path) -> None:
    """Removes the empty process logs (a helper that said nothing leaves nothing)."""
    for f in logs.glob("*.log"):
        if f.stat().st_size == 0:
            f.unlink()


def _in_folder(value: object, out: Path) -> object:
    """`value` (a process's JSON) with each path inside the run folder `out` as its name there."""
    if isinstance(value, dict):
        return {k: _in_folder(v, out) for k, v in value.items()}
    if isinstance(value, list):
        return [_in_folder(v, out) for v in value]
    if isinstance(value, str) and value.startswith(f"{out}/"):
        return value[len(str(out)) + 1 :]
    return value


def _here() -> bool:
    """True where vcan0 exists: the guest or namespace of hil-env.sh, or a native vcan."""
    return Path(f"/sys/class/net/{IFACE}").exists()


def _args(o: RunOptions) -> list[str]:
    a = ["--trajectory", o.trajectory]
    a += ["--outer-loop", o.outer_loop] if o.outer_loop else []
    a += ["--duration", repr(float(o.duration_s)), "--clock", o.clock]
    if o.rate_hz:
        a += ["--rate", repr(float(o.rate_hz))]
    if o.config:
        a += ["--config", str(Path(o.config).resolve())]
    if o.scenario:
        a += ["--scenario", str(Path(o.scenario).resolve())]
    if o.faults:
        a += ["--faults", str(Path(o.faults).resolve())]
    if o.out:
        a += ["--out", str(Path(o.out).resolve())]
    if not o.plots:
        a += ["--no-plots"]
    if o.live_port:
        a += ["--live", "--live-port", str(o.live_port)]
        a += ["--live-wait"] if o.live_wait else []
    return a


def run_rig(o: RunOptions) -> int:
    """Runs the rig here if vcan0 exists; in a fresh network namespace with its own vcan0 where
    the kernel has vcan (the native path, as root); else inside the test guest. Returns the exit
    code."""
    o.out = o.out or RESULTS_DIR / "run" / time.strftime("%Y%m%d-%H%M%S")
    if o.drives == "external" or o.can:
        return _run_on_interface(o)
    if o.configure_only:
        raise RigError("--configure-only needs --can IFACE (or --drives external)")
    if _here():
        return _run_here(o)
    from stewart_hil.rig.vcan import kernel_has_can

    if kernel_has_can():
        if o.live_port:
            raise RigError(
                f"--live serves from the rig's own network; the namespace this run would make "
                f"is not reachable from here: create {IFACE} here (`sudo ./hil vcan up`) and "
                "run again"
            )
        return _run_in_netns(o)
    from stewart_hil.rig.vm import run_in_vm

    print("stewart-hil run: no vcan0 on this machine; running the rig in the test guest (TCG)")
    cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", f"{progress.ENV}=forward"]
    cmd += [f"{REPORT_ENV}=host", sys.executable, "-m", "stewart_hil.cli", "run"]
    if o.clock == "auto":
        # The TCG guest runs code 30-48x slower than the host (docs/benchmarks.md): 500 Hz
        # realtime does not fit its CPU budget; lockstep runs the same cycle at whatever pace.
        o.clock = "lockstep"
    out = Path(o.out)
    out.mkdir(parents=True, exist_ok=True)
    ports = (o.live_port,) if o.live_port else ()
    if ports:
        print(f"stewart-hil run: Foxglove: ws://127.0.0.1:{o.live_port} (forwarded to the guest)")
    rc = run_in_vm(
        [*cmd, *_args(o)], rwdirs=[RESULTS_DIR.resolve(), out.resolve()], forward_ports=ports
    )
    # The report reads only the run's files: here it takes seconds, in the TCG guest minutes.
    return finish(out.resolve(), bool(o.faults), o.animate_s, o.plots) if rc == 0 else rc


def _follow(ctl: subprocess.Popen, log: Path, timeout_s: float) -> int:
    """Waits for the controller, showing its progress lines (cycles, rate, ETA) as they come."""
    shown = progress.RunProgress()
    deadline = time.monotonic() + timeout_s
    with log.open() as f:
        while True:
            rc = ctl.poll()
            for text in f.readlines():
                if line := shown.line(text):
                    progress.show(line)
            if rc is not None:
                progress.end()
                return rc
            if time.monotonic() > deadline:
                progress.end()
                raise RigError(
                    f"stewart-controller did not finish within {timeout_s:.0f} s (see {log})"
                )
            time.sleep(0.25)


def _run_in_netns(o: RunOptions) -> int:
    """The native path without a vcan0 here: the rig in a network namespace of its own
    (tools/vm/hil-env.sh makes vcan0, vcan1 and LCM's loopback multicast inside it)."""
    from stewart_hil.rig.netns import NetnsError, run_in_netns

    if os.geteuid() != 0:
        raise RigError(
            f"no {IFACE} here and creating one needs root: run as root (the rig then runs in a "
            f"network namespace of its own), or create it with `sudo ./hil vcan up`"
        )
    print(
        f"stewart-hil run: no {IFACE} here; this kernel has vcan: running the rig natively in a"
        " network namespace of its own",
        flush=True,
    )
    out = Path(o.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", f"{REPORT_ENV}=host", sys.executable]
    cmd += ["-m", "stewart_hil.cli", "run"]
    try:
        rc = run_in_netns([*cmd, *_args(o)])
    except NetnsError as e:
        raise RigError(str(e)) from e
    # As from the guest: the report (and the animation, which is no flag of `run`) here.
    return finish(out, bool(o.faults), o.animate_s, o.plots) if rc == 0 else rc


def _run_on_interface(o: RunOptions) -> int:
    """The rig on an interface the user names (--can, or the rig file's bus.interface), here:
    checked first (exists, up, CAN, the rig file's bitrate), then with or without the plant."""
    from stewart_hil.rig.interface import InterfaceError, check_interface

    if o.drives not in ("plant", "external"):
        raise RigError(f"--drives {o.drives}: give plant or external")
    if o.faults:
        raise RigError(
            "--faults runs the plant behind stewart-faultbridge on the rig's own vcan0 and vcan1:"
            " not with --can or --drives external"
        )
    try:
        bus = rig_settings(o.config)["resolved"]["bus"]
    except ValueError as e:
        raise RigError(str(e)) from e
    iface = o.can or bus["interface"]
    try:
        link = check_interface(iface, bus)
    except InterfaceError as e:
        raise RigError(str(e)) from e
    print(f"stewart-hil run: {link.describe()}; drives: {o.drives}", flush=True)
    if o.configure_only:
        return _configure_only(o, iface)
    return _run_here(o, iface)


def _configure_only(o: RunOptions, iface: str) -> int:
    """stewart-controller --configure-only on `iface` (with the plant first for --drives
    plant); its JSON lines on stdout, its exit code."""
    out = Path(o.out).resolve()
    logs = run_logs(out)
    config = ["--config", str(o.config)] if o.config else []
    plant = None
    try:
        if o.drives == "plant":
            plant = _start_plant(logs, iface, "realtime", None, config, o.scenario)
        cmd = [str(binary("stewart-controller")), "--can", iface, "--configure-only", *config]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    finally:
        if plant:
            _stop(plant)
    (out / "configure.json").write_text(r.stdout)
    (logs / "controller.log").write_text(r.stderr)
    _drop_empty(logs)
    sys.stdout.write(r.stdout)
    sys.stderr.write(r.stderr)
    return r.returncode


def _run_here(o: RunOptions, iface: str = IFACE) -> int:
    clock = "realtime" if o.clock == "auto" else o.clock
    external = o.drives == "external"
    out = Path(o.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    use_mpl_config_dir()
    url = os.environ.get("LCM_DEFAULT_URL", LCM_URL)
    if not url.endswith("ttl=0"):
        raise RigError(f"LCM URL {url} must end with ttl=0 (nothing may leave this machine)")
    config = ["--config", str(o.config)] if o.config else []
    if clock == "lockstep" and in_guest() and not o.config and not external:
        cfg = write_rig_variant(out / "guest-lockstep", GUEST_LOCKSTEP)
        config = ["--config", str(cfg)]
        times = ", ".join(f"{k} {v}" for k, v in GUEST_LOCKSTEP.items())
        print(f"stewart-hil run: lockstep in the TCG guest: config/rig.toml with {times}")
    log = out / "rig.lcmlog"
    logs = run_logs(out)
    procs: list[subprocess.Popen] = []
    live = None
    try:
        procs.append(start_logger(log, url, logs=logs))
        if o.live_port:
            # In the guest on its NIC, which only the host's forwarded 127.0.0.1 port reaches.
            host = "0.0.0.0" if in_guest() else "127.0.0.1"
            if not in_guest():
                print(f"stewart-hil run: Foxglove: ws://127.0.0.1:{o.live_port}", flush=True)
            rig_file = Path(o.config) if o.config else None
            live = start_live(logs, url, o.live_port, host, rig_file, o.live_wait)
            procs.append(live)
        bridge = start_bridge(logs, url, iface)
        procs.append(bridge)
        faults = (
            start_faultbridge(logs, url, Path(o.faults), Path(o.config) if o.config else None)
            if o.faults
            else None
        )
        if faults:
            procs.append(faults)
        plant = None
        if not external:
            plant_iface = PLANT_IFACE if faults else iface
            plant = _start_plant(logs, plant_iface, clock, url, config, o.scenario)
            procs.append(plant)
        ctl_cmd = [str(binary("stewart-controller")), "--can", iface, "--clock", clock]
        ctl_cmd += lockstep_pace_args(clock)
        ctl_cmd += ["--trajectory", o.trajectory]
        ctl_cmd += ["--outer-loop", o.outer_loop] if o.outer_loop else []
        ctl_cmd += ["--duration", repr(float(o.duration_s)), "--lcm", url]
        ctl_cmd += ["--csv", str(out / "controller.csv")]
        ctl_cmd += ["--fault-record", str(out / "fault-record.csv")] + config
        ctl_cmd += ["--progress", "1"]
        if o.rate_hz:
            ctl_cmd += ["--rate", repr(float(o.rate_hz))]
        print(f"stewart-hil run: {clock} rig on {iface}: {' '.join(ctl_cmd[1:])}", flush=True)
        ctl_err = logs / "controller.log"
        # Boot (<= 3 s + 0.5 s per SDO), the run, and the safe stop; the guest is slow.
        timeout_s = 120.0 + 60.0 * o.duration_s
        with (logs / "controller.json").open("w") as js, ctl_err.open("w") as err:
            ctl = subprocess.Popen(ctl_cmd, stdout=js, stderr=err)
            procs.append(ctl)
            rc = _follow(ctl, ctl_err, timeout_s)
        # The plant, then the bridge (it publishes what it holds on SIGINT), then the logger.
        if plant:
            _stop(plant)
        if faults:
            _stop(faults)
        _stop(bridge)
        _settle(log, quiet_s=1.5)
    finally:
        for p in reversed(procs):
            # The live server shows what it still holds before it ends (viz.live.DRAIN_S).
            _stop(p, timeout_s=DRAIN_S + 10.0 if p is live else 10.0)
        _drop_empty(logs)
    ctl_text = (logs / "controller.json").read_text().strip()
    if rc != 0 or not ctl_text:
        raise RigError(f"stewart-controller failed ({rc}): {ctl_err.read_text().strip()[-2000:]}")
    if bridge.returncode != 0 or not (logs / "can2lcm.json").read_text().strip():
        text = (logs / "can2lcm.log").read_text() if (logs / "can2lcm.log").exists() else ""
        raise RigError(f"stewart-can2lcm failed ({bridge.returncode}): {text}")
    if os.environ.get(REPORT_ENV) == "host":
        return 0
    return finish(out, bool(o.faults), o.animate_s, o.plots)


def finish(out: Path, faults: bool, animate_s: float | None = None, plots: bool = True) -> int:
    """The report of a finished run from its directory (log and the processes' summaries),
    printed; where the processes ran (the guest) need not be where this runs. `plots`: also the
    PNGs."""
    log = out / "rig.lcmlog"
    logs = out / RUN_LOGS
    process = json.loads((logs / "controller.json").read_text())
    bridged = json.loads((logs / "can2lcm.json").read_text())
    from stewart_hil.provenance import provenance

    processes = {
        p.stem: _in_folder(json.loads(p.read_text() or "{}"), out)
        for p in sorted(logs.glob("*.json"))
    }
    files = {k: out / f for k, f in RUN_FILES.items() if (out / f).exists()}
    run = {"provenance": provenance(), "processes": processes, "files": files}
    t0 = time.monotonic()
    print(f"stewart-hil run: the report from {log.name} ...", flush=True)
    summary = report.report(log, out, plots=plots, run=run)
    print(f"stewart-hil run: report done in {time.monotonic() - t0:.0f} s", flush=True)
    print(report.summary_text(summary))
    print(
        f"controller process: allocations in tick: {process['allocations_in_tick']}, "
        f"overruns {process['overruns']}, late cycles {process['late_cycles']}, "
        f"kernel drops {process['kernel_drops']}, SYNCs {process['syncs']}, "
        f"SCHED_FIFO {process['realtime']['fifo']}, memory locked "
        f"{process['realtime']['memory_locked']}"
    )
    print(
        f"telemetry in the log: {summary['cycles']} of {process['lcm_published']} cycles published"
        f" (controller.csv has all {process['cycles']})"
    )
    bus = summary.get("bus", {})
    print(
        f"bus in the log: {bus.get('frames', 0)} of {bridged['frames']} frames bridged "
        f"(stewart-can2lcm: kernel drops {bridged['kernel_drops']}, own drops "
        f"{bridged['own_drops']})"
    )
    if faults:
        fb = json.loads((logs / "faultbridge.json").read_text() or "{}")
        applied = ", ".join(
            f"{r['name'] or r['action']} x{r['applied']}" for r in fb.get("rules", [])
        )
        lat = fb.get("latency_us", {})
        print(
            f"fault bridge: {applied or 'no rules'}; forwarding latency p50 {lat.get('p50')} us, "
            f"p99 {lat.get('p99')} us; send failures {fb.get('send_failures')}"
        )
    if animate_s:
        from stewart_hil.logs.animate import animate

        t0 = time.monotonic()
        path = animate(log, out, animate_s)
        print(
            f"animation of the first {animate_s:g} s: {path.name} ({time.monotonic() - t0:.0f} s)"
        )
    where = within(out, ROOT)
    print(f"log, CSV, summary{' and plots' if plots else ' (no plots: --no-plots)'}: {where}")
    return 0
