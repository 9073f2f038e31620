"""The rig's processes, started and stopped: lcm-logger, stewart-can2lcm, stewart-faultbridge
and stewart-plant, each waited for until it is ready, and the stop that gives SIGINT first."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from stewart_hil.errors import HilError
from stewart_hil.paths import (
    binary,
    rig_settings,
)

IFACE = "vcan0"
PLANT_IFACE = "vcan1"  # the plant's bus when stewart-faultbridge sits between (--faults)
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
# The logger's receive buffer [bytes]: a lockstep run publishes bursts faster than the logger
# writes; 16 MiB holds seconds of the rig's traffic (net.core.rmem_max caps it: hil-env.sh
# raises that in the guest).
LOGGER_RCVBUF = 16 << 20
LOGGER_PROBE = "STEWART_LOGGER_PROBE"  # published until the logger has written it
# The same holds for the rig behind stewart-faultbridge, which every TPDO crosses twice (SYNC out,
# TPDO back; p50 1.6 ms, p99 12.5 ms each in the guest, docs/benchmarks.md): the fault catalog
# runs with it (with GUEST_RT a healthy catalog case reacted to late TPDOs in 1 of 20 runs).


class RigError(HilError):
    """A rig run that could not start or did not finish; says which process and why."""


def _wait_for(path: Path, text: str, proc: subprocess.Popen, name: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise RigError(f"{name} exited ({proc.returncode}): {path.read_text().strip()}")
        time.sleep(0.05)
    raise RigError(f"{name} did not start within {timeout_s} s: {path.read_text().strip()}")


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


# --live-wait: how long a run waits for a Foxglove client before it gives up [s].
LIVE_WAIT_S = 600.0


def start_live(
    out: Path,
    url: str,
    port: int,
    host: str,
    rig_file: Path | None = None,
    wait_for_client: bool = False,
) -> subprocess.Popen:
    """Starts `stewart-hil live` on `url` serving ws://`host`:`port` (its own niced process,
    off the rig's path); returns once it serves, or with `wait_for_client` once a client has
    subscribed to /tf. Its output goes to `out`/live.log, its counts to `out`/live.json at the
    end."""
    err = out / "live.log"
    cmd = [sys.executable, "-m", "stewart_hil.cli", "live", "--lcm", url, "--port", str(port)]
    cmd += ["--host", host, "--summary", str(out / "live.json")]
    cmd += ["--config", str(rig_file)] if rig_file else []
    with err.open("w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
    try:
        # The interpreter's start and the SDK's import: 1 s here, 10-15 s in the TCG guest.
        _wait_for(err, "stewart-live: serving", p, "stewart-hil live", timeout_s=120.0)
        if wait_for_client:
            print(
                f"stewart-hil run: waiting up to {LIVE_WAIT_S:.0f} s for a Foxglove client on "
                f"port {port} (--live-wait) ...",
                flush=True,
            )
            # Each subscription is a line of its own (viz.live.SUBSCRIBED): its end names it.
            name = "stewart-hil live (no Foxglove client subscribed to /tf)"
            _wait_for(err, " subscribed to /tf\n", p, name, LIVE_WAIT_S)
    except RigError:
        _stop(p)
        raise
    return p
