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
import signal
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
    write_rig_variant,
)
from stewart_hil.rig import progress

IFACE = "vcan0"
PLANT_IFACE = "vcan1"  # the plant's bus when stewart-faultbridge sits between (--faults)
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
# The logger's receive buffer [bytes]: a lockstep run publishes bursts faster than the logger
# writes; 16 MiB holds seconds of the rig's traffic (net.core.rmem_max caps it: hil-env.sh
# raises that in the guest).
LOGGER_RCVBUF = 16 << 20
LOGGER_PROBE = "STEWART_LOGGER_PROBE"  # published until the logger has written it
# The lockstep rig's pace in the TCG guest: at least this long between SYNCs [ms]. lcm-logger's
# LCM library queues at most 2000 received messages (1 MB) for its writer, and an unpaced
# lockstep cycle in the guest (about 3 ms) publishes faster than the guest's logger writes: its
# log loses frames and telemetry. At a 10 ms pace the logger keeps every message
# (test_hil_run checks that the log has them all).
GUEST_LOCKSTEP_MIN_PERIOD_MS = 10.0
# The wall-time watchdogs of a lockstep run in the guest (rig-file keys). Lockstep takes the guest's
# timing out of the cycle, but the heartbeats are wall time, and the TCG guest at times freezes
# whole, for up to about a second (the longest truth gap of a realtime soak: 996 ms). Freezes
# made from outside (qemu SIGSTOP for 0.6 s every 4.6 s, docs/soak.md) trip
# config/rig.toml's 200 ms consumer time (0x1016: EMCY from every drive) and its 250 ms drive
# timeout ("drive heartbeat lost"); 1.2 s freezes trip the 0.5 s SDO timeout at boot. Twice the
# longest freeze, 2 s, for all three. A real loss still shows, 2 s later; the catalog's heartbeat
# cases use their own settings (faults.RT). The enable and stop timeouts count cycles, which a
# freeze does not run.
GUEST_LOCKSTEP = {
    "drive_consumer_time_ms": "2000",
    "drive_heartbeat_timeout_ms": "2000",
    "sdo_timeout_s": "2.0",
}
RUN_LOGS = "logs"  # the processes' own output in a run folder (run_logs)
# The run folder's results besides the log and the plots (summary.json's `files`).
RUN_FILES = {
    "controller_csv": "controller.csv",
    "fault_record": "fault-record.csv",
    "processes": RUN_LOGS,
    "rig_file": "guest-lockstep/rig.toml",
}
REPORT_ENV = "STEWART_HIL_REPORT"  # "host": the guest's run leaves the report to the host


def in_guest() -> bool:
    """True inside the test guest (stewart_hil.vm sets STEWART_HIL_GUEST=1 there)."""
    return os.environ.get("STEWART_HIL_GUEST") == "1"


def lockstep_pace_args(clock: str) -> list[str]:
    """stewart-controller's arguments for the guest's lockstep pace (GUEST_LOCKSTEP_MIN_PERIOD_MS):
    none outside the guest or in realtime."""
    if clock == "lockstep" and in_guest():
        return ["--lockstep-min-period-ms", repr(GUEST_LOCKSTEP_MIN_PERIOD_MS)]
    return []


# The realtime settings of the test guest (rig-file keys; tests/python/test_hil_*.py, the fault
# catalog). 50 Hz in the guest: the controller's tick takes up to ~7 ms there and the plant's
# physics catch-up delays its TPDOs by up to ~8 ms (docs/controller.md); at 100 Hz cycles overran.
# The observer's poles follow the rate (omega T = 1), the plant steps 2 ms, and the drive's
# response allowance is 12 ms of the 20 ms period (the worst TPDO seen was 8.2 ms after SYNC).
# The TCG guest at times freezes both processes for 20-40 ms (a run's cycle 144: no TPDO within
# 12.7 ms, the next cycle 40 ms later, wake-up latency normal): two cycles in a row can miss, so
# the supervisor's tolerance here is 3 (docs/controller.md); the default config keeps 2.
GUEST_RT = {
    "rate_hz": "50.0",
    "observer_omega_rad_s": "50.0",
    # No disturbance observer in the guest's realtime runs: the fault catalog's bounds and its
    # measured reactions (docs/fault-catalog.md) were derived and measured without one.
    "disturbance_observer_omega_rad_s": "0.0",
    "substep_s": "2.0e-3",
    # The same 2 ms near contacts, stops and brakes: finer steps there would take the TCG
    # guest's plant more CPU than a 20 ms period has during every quick stop.
    "contact_substep_s": "2.0e-3",
    "drive_response_s": "0.012",
    "missing_tpdo_cycles": "3",
    # The drives' own watchdogs are not what the rig's realtime tests check (test_hil_plant and
    # the C++ tests do): off, and the master's heartbeat timed out after 2 s, over three times
    # the longest stall of the guest's plant measured (0.64 s, docs/timing.md). With them on, the
    # drives reacted to such a stall before the muted heartbeat did (1 of 7 repeated runs: EMCY
    # first).
    "sync_timeout_periods": "0",
    "rpdo_timeout_periods": "0",
    "drive_consumer_time_ms": "2000",
}
# A peer slower to answer: Python drives in the guest (tests/python/mini_drives.py) answer a SYNC
# 2.3-3.5 ms after it at the median but up to 16.9 ms (10 runs; p50 5.2-8.1 ms while they built
# each answer in the interpreter; docs/timing.md): at 50 Hz they get 16 ms to answer (the tick
# computes in ~1 ms, the RPDOs take 0.6 ms of bus) and a tolerance of 4 late cycles in a row.
# A lower rate is no way out: at 25 Hz (omega_r T = 1.4) the controller's prediction diverges
# even against fixed positions. If the peer is late more often than that, the supervisor's quick
# stop is the right answer: a test then checks that it was justified and does its other checks
# on the cycles before.
GUEST_RT_SLOW_PEER = {**GUEST_RT, "drive_response_s": "0.016", "missing_tpdo_cycles": "5"}
# The same holds for the rig behind stewart-faultbridge, which every TPDO crosses twice (SYNC out,
# TPDO back; p50 1.6 ms, p99 12.5 ms each in the guest, docs/benchmarks.md): the fault catalog
# runs with it (with GUEST_RT a healthy catalog case reacted to late TPDOs in 1 of 20 runs).


class RigError(RuntimeError):
    """A rig run that could not start or did not finish; says which process and why."""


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
    rc = run_in_vm([*cmd, *_args(o)], rwdirs=[RESULTS_DIR.resolve(), out.resolve()])
    # The report reads only the run's files: here it takes seconds, in the TCG guest minutes.
    return finish(out.resolve(), bool(o.faults), o.animate_s, o.plots) if rc == 0 else rc


def _wait_for(path: Path, text: str, proc: subprocess.Popen, name: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise RigError(f"{name} exited ({proc.returncode}): {path.read_text().strip()}")
        time.sleep(0.05)
    raise RigError(f"{name} did not start within {timeout_s} s: {path.read_text().strip()}")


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


def _stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """SIGINT (the safe stop), SIGKILL after `timeout_s`; a SIGSTOPped process is continued."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def start_bridge(out: Path, url: str, iface: str = IFACE) -> subprocess.Popen:
    """Starts stewart-can2lcm on `iface` and waits until its socket is open."""
    ready = out / "can2lcm.ready"
    ready.unlink(missing_ok=True)
    err = out / "can2lcm.log"
    cmd = [str(binary("stewart-can2lcm")), "--can", iface, "--lcm", url]
    cmd += ["--ready-file", str(ready)]
    p = subprocess.Popen(cmd, stdout=(out / "can2lcm.json").open("w"), stderr=err.open("w"))
    _wait_for_file(ready, p, "stewart-can2lcm", err)
    return p


def lcm_tool(name: str) -> Path:
    """The lcm wheel's own binary `name` (lcm-logger, lcm-logplayer, ...). Not .venv/bin's
    wrapper: that runs it as a child and, on SIGINT, exits without passing the signal on, so
    the real logger never flushes; and its Python start-up takes seconds in the guest."""
    import lcm

    exe = (Path(lcm.__file__).parent.parent / "bin" / name).resolve()
    if not exe.is_file():
        raise RigError(f"{name} not found at {exe} (./hil installs the lcm wheel)")
    return exe


def start_logger(
    log: Path, url: str, timeout_s: float = 20.0, logs: Path | None = None
) -> subprocess.Popen:
    """Starts lcm-logger on `url` (a large receive buffer) writing `log`; returns once a probe
    message published here has reached the log (the logger is subscribed and writing). Its own
    output goes to `logs`/lcm-logger.log (default: the log's directory)."""
    import lcm

    own = (logs or log.parent) / "lcm-logger.log"

    sep = "&" if "?" in url else "?"
    p = subprocess.Popen(
        [
            str(lcm_tool("lcm-logger")),
            "-q",
            "-f",
            "--flush-interval=20",
            f"--lcm-url={url}{sep}recv_buf_size={LOGGER_RCVBUF}",
            str(log),
        ],
        stdout=own.open("w"),
        stderr=subprocess.STDOUT,
    )
    try:
        probe = lcm.LCM(url)
    except (RuntimeError, OSError) as e:
        _stop(p)
        raise RigError(
            f"cannot open LCM at {url} ({e}): is there a multicast route? "
            "(tools/vm/hil-env.sh adds one on lo)"
        ) from e
    deadline = time.monotonic() + timeout_s
    while not (log.exists() and log.stat().st_size > 0):
        if p.poll() is not None:
            text = own.read_text().strip()
            raise RigError(f"lcm-logger exited ({p.returncode}): {text}")
        if time.monotonic() > deadline:
            _stop(p)
            raise RigError(f"lcm-logger wrote nothing to {log} within {timeout_s} s")
        probe.publish(LOGGER_PROBE, b"")
        time.sleep(0.05)
    return p


def _settle(log: Path, quiet_s: float = 0.6, timeout_s: float = 15.0) -> None:
    """Waits until lcm-logger has written what it received: the log stops growing."""
    deadline = time.monotonic() + timeout_s
    size, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        now_size = log.stat().st_size if log.exists() else 0
        if now_size != size:
            size, since = now_size, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.1)


def bridge_fifo_priority(rig_file: Path | None = None) -> int:
    """The fault bridge's SCHED_FIFO priority: one above the controller's (`rig_file`'s, or
    config/rig.toml's), 0 where the controller runs without one. The bridge is the wire: below
    the controller, a controller woken by the first of two frames the bridge sends back to back
    (a duplicate) preempts it on their CPU, runs its cycle and sends the next SYNC before the
    second (in catalog case 10 such a reordered duplicate made a false reaction)."""
    try:
        prio = int(rig_settings(rig_file)["resolved"]["controller"]["fifo_priority"])
    except ValueError:
        return 0  # the controller refuses a broken file with its line; the bridge need not
    return min(99, prio + 1) if prio > 0 else 0


def start_faultbridge(
    out: Path, url: str, rules: Path, rig_file: Path | None = None
) -> subprocess.Popen:
    """Starts stewart-faultbridge between vcan0 (the controller) and vcan1 (the plant) with
    `rules`, publishing its injections on `url`, above the controller's priority
    (bridge_fifo_priority); returns once both sockets are open."""
    if not Path(f"/sys/class/net/{PLANT_IFACE}").exists():
        raise RigError(f"--faults needs a second interface {PLANT_IFACE} (tools/vm/hil-env.sh)")
    ready = out / "faultbridge.ready"
    ready.unlink(missing_ok=True)
    err = out / "faultbridge.log"
    cmd = [
        str(binary("stewart-faultbridge")),
        "--controller-can",
        IFACE,
        "--plant-can",
        PLANT_IFACE,
    ]
    cmd += ["--faults", str(rules), "--lcm", url, "--ready-file", str(ready)]
    cmd += ["--fifo-priority", str(bridge_fifo_priority(rig_file))]
    p = subprocess.Popen(cmd, stdout=(out / "faultbridge.json").open("w"), stderr=err.open("w"))
    _wait_for_file(ready, p, "stewart-faultbridge", err)
    return p


def _wait_for_file(ready: Path, p: subprocess.Popen, name: str, err: Path) -> None:
    deadline = time.monotonic() + 20.0
    while not ready.exists():
        if p.poll() is not None:
            raise RigError(f"{name} exited ({p.returncode}): {err.read_text().strip()}")
        if time.monotonic() > deadline:
            _stop(p)
            raise RigError(f"{name} did not start within 20 s: {err.read_text()}")
        time.sleep(0.05)
    ready.unlink()  # a signal between two processes, nothing a run folder keeps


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


def _start_plant(
    out: Path, iface: str, clock: str, url: str | None, config: list[str], scenario: Path | None
) -> subprocess.Popen:
    plant_err = out / "plant.log"
    cmd = [str(binary("stewart-plant")), "--can", iface, "--clock", clock]
    cmd += ["--lcm", url] if url else []
    cmd += config + (["--scenario", str(scenario)] if scenario else [])
    plant = subprocess.Popen(cmd, stdout=(out / "plant.json").open("w"), stderr=plant_err.open("w"))
    _wait_for(plant_err, "6 drives on", plant, "stewart-plant", 20.0)
    return plant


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
    try:
        procs.append(start_logger(log, url, logs=logs))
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
            _stop(p)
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
    where = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    print(f"log, CSV, summary{' and plots' if plots else ' (no plots: --no-plots)'}: {where}")
    return 0
