"""One case's run: the rig (lcm-logger, plant, stewart-faultbridge, controller) in the
guest's realtime settings with the fault injected, then measured and checked."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from stewart_hil.paths import (
    binary,
    write_rig_variant,
)
from stewart_hil.rig.guest import lockstep_pace_args
from stewart_hil.rig.processes import _settle, _stop, _wait_for, start_faultbridge, start_logger

from .bounds import CIRCLE_PERIOD_S, CIRCLE_RADIUS_M
from .case import Case, Result
from .measure import _measure
from .settings import IFACE, LCM_URL, PLANT_IFACE, RT, T_S


def _reset_at(ctl: subprocess.Popen, csv_path: Path, rows: int) -> None:
    """SIGUSR1 to the controller once its CSV has `rows` cycles, and twice more 5 cycles apart."""
    for target in (rows, rows + 5, rows + 10):
        while ctl.poll() is None:
            if csv_path.exists() and csv_path.read_bytes().count(b"\n") > target:
                ctl.send_signal(signal.SIGUSR1)
                break
            time.sleep(0.02)


def _summary(path: Path) -> dict:
    """The JSON summary a process printed last on stdout ({} if none: it was killed)."""
    text = path.read_text().strip() if path.exists() else ""
    return json.loads(text.splitlines()[-1]) if text else {}


def _start(name: str, argv: list[str], out: Path) -> subprocess.Popen:
    """`argv` with stdout to out/NAME.json and stderr to out/NAME.log."""
    with (out / f"{name}.json").open("w") as js, (out / f"{name}.log").open("w") as err:
        return subprocess.Popen(argv, stdout=js, stderr=err)


# A run the guest degraded (a reaction outside the injection's reach, Result.invalid) is run
# again, up to this many runs in all. The catalog's first three full runs: 4 such runs in 60
# (before the injection: case 10, late TPDOs in cycles 45-47; case 12, 16 overruns and late TPDOs
# by cycle 43; case 22, FK failed at cycle 27; after it: case 25, a missing TPDO run 57 cycles
# after a 5-period stall), so three runs leave about (4/60)^3 = 3e-4 per case, 0.6 % per
# catalog.
ATTEMPTS = 3


def run_case_retrying(c: Case, out: Path, plot: bool = True) -> Result:
    """run_case, again (into out/attempt-N) while the rig reacted before the injection."""
    r = run_case(c, out, plot)
    for k in range(2, ATTEMPTS + 1):
        if not r.invalid:
            break
        print(f"case {c.number}: {'; '.join(r.problems)}: running it again ({k} of {ATTEMPTS})")
        r = run_case(c, out / f"attempt-{k}", plot)
        r.attempts = k
    return r


def run_case(c: Case, out: Path, plot: bool = True) -> Result:
    """Runs case `c` here (vcan0 and vcan1 must exist: the guest or hil-env.sh's namespace);
    `plot`: also write out/case-N.png (matplotlib takes seconds to load in the guest)."""
    out.mkdir(parents=True, exist_ok=True)
    if c.refusals:
        return _run_refusals(c, out)
    for iface in (IFACE, PLANT_IFACE):
        if not Path(f"/sys/class/net/{iface}").exists():
            raise RuntimeError(f"the fault catalog needs {iface} (tools/vm/hil-env.sh)")
    cfg = write_rig_variant(out, {**RT, **c.rig})
    rules = out / "rules.toml"
    rules.write_text("seed = 1\n" + c.rules)
    url = os.environ.get("LCM_DEFAULT_URL", LCM_URL)
    log = out / "case.lcmlog"
    procs: list[subprocess.Popen] = [start_logger(log, url)]
    res = Result(c, out=out)
    sig_ns: int | None = None
    acted_ns: int | None = None
    try:
        bridge = start_faultbridge(out, url, rules, cfg)
        procs.append(bridge)
        plant_cmd = [str(binary("stewart-plant")), "--can", PLANT_IFACE, "--config", str(cfg)]
        plant_cmd += ["--lcm", url, "--clock", c.clock]
        if c.scenario:
            (out / "scenario.toml").write_text(c.scenario)
            plant_cmd += ["--scenario", str(out / "scenario.toml")]
        plant = _start("plant", plant_cmd, out)
        procs.append(plant)
        _wait_for(out / "plant.log", "6 drives on", plant, "stewart-plant", 30.0)
        ctl_cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        ctl_cmd += ["--trajectory", c.trajectory, "--duration", repr(c.duration_s)]
        if c.trajectory == "circle":
            ctl_cmd += ["--circle-radius", repr(CIRCLE_RADIUS_M)]
            ctl_cmd += ["--circle-period", repr(CIRCLE_PERIOD_S)]
        ctl_cmd += ["--clock", c.clock]
        # The guest's lockstep pace (rig.GUEST_LOCKSTEP_MIN_PERIOD_MS: lcm-logger keeps every
        # truth message at it). Unpaced, the next SYNC followed the sixth TPDO within the
        # tick's compute time, so a duplicate the bridge sent late (case 10) could cross that
        # SYNC and be taken as the next cycle's TPDO1 (TPDO1 carries no SYNC counter); the
        # controller then runs one SYNC behind, and when the plant's frames catch up, two in
        # one cycle are a conflict (case 10 reacted so in about one unpaced run in five).
        ctl_cmd += lockstep_pace_args(c.clock)
        ctl_cmd += ["--csv", str(out / "controller.csv")]
        ctl_cmd += ["--fault-record", str(out / "fault-record.csv")]
        ctl = _start("controller", ctl_cmd, out)
        procs.append(ctl)
        _wait_for(out / "controller.log", "-> running", ctl, "stewart-controller", 120.0)
        if c.signal:
            who, sig, at_s, resume_s = c.signal
            target = plant if who == "plant" else ctl
            time.sleep(at_s)
            sig_ns = time.monotonic_ns()
            target.send_signal(sig)
            if sig == signal.SIGSTOP:
                time.sleep(resume_s)
                target.send_signal(signal.SIGCONT)
        elif c.action:
            at_s, cmd, after_s, undo = c.action
            with _Link() if cmd[:2] == ["ip", "link"] else _Batch(cmd[0]) as b:
                time.sleep(at_s)
                sig_ns = time.monotonic_ns()
                b.do(cmd[1:])
                acted_ns = time.monotonic_ns()
                time.sleep(after_s)
                b.do(undo[1:])
        if c.expect.recover:
            # The fault reset (SIGUSR1) at 3/4 of the run's cycles, well after the injection's
            # window, three times 5 cycles apart as an operator presses it again: a reset is
            # refused while TPDOs are missing, which a guest stall made them once (cycle 118),
            # and ignored once the rig is back.
            at = int(0.75 * c.duration_s / T_S)
            threading.Thread(
                target=_reset_at, args=(ctl, out / "controller.csv", at), daemon=True
            ).start()
        try:
            ctl.wait(timeout=120 + 60 * c.duration_s)
        except subprocess.TimeoutExpired:
            res.problems.append("the controller did not finish")
        time.sleep(c.settle_s)
        for p in (plant, bridge):
            _stop(p)
        _settle(log, quiet_s=1.0)
    finally:
        for p in reversed(procs):
            _stop(p)
    res.controller = _summary(out / "controller.json")
    res.plant = _summary(out / "plant.json")
    res.bridge = _summary(out / "faultbridge.json")
    _measure(res, out, sig_ns, plot, acted_ns)
    return res


class _Link:
    """`ip link set IFACE up|down` as the one ioctl it is (SIOCSIFFLAGS): done when it
    returns, in microseconds where an `ip` process under TCG took 5 cycles."""

    SIOCGIFFLAGS, SIOCSIFFLAGS, IFF_UP = 0x8913, 0x8914, 0x1

    def do(self, args: list[str]) -> None:
        import fcntl
        import socket
        import struct

        _, _, iface, state = args  # link set IFACE up|down
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            req = struct.pack("16sH", iface.encode(), 0)
            flags = struct.unpack("16sH", fcntl.ioctl(s, self.SIOCGIFFLAGS, req)[:18])[1]
            flags = flags | self.IFF_UP if state == "up" else flags & ~self.IFF_UP
            fcntl.ioctl(s, self.SIOCSIFFLAGS, struct.pack("16sH", iface.encode(), flags))

    def __enter__(self) -> _Link:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


class _Batch:
    """`ip` or `tc` reading commands from stdin (-batch), started ahead of time: under TCG
    starting either takes 0.2-0.9 s (measured: 13 and 43 cycles at 50 Hz), a command given to a
    running one takes effect at once. do() returns once a `show` after the command answered, so
    the command has acted by then."""

    def __init__(self, tool: str) -> None:
        self.tool = tool
        self.p = subprocess.Popen(
            ["stdbuf", "-oL", tool, "-force", "-batch", "-"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def do(self, args: list[str]) -> None:
        assert self.p.stdin and self.p.stdout
        self.p.stdin.write(" ".join(args) + f"\n{args[0]} show dev {IFACE}\n")
        self.p.stdin.flush()
        while True:  # the answer to the show: a line naming the interface or its qdisc
            line = self.p.stdout.readline()
            if not line:
                err = self.p.stderr.read() if self.p.stderr else ""
                raise RuntimeError(f"{self.tool} {' '.join(args)}: ended: {err.strip()}")
            if f"{IFACE}:" in line or line.startswith("qdisc "):
                return

    def __enter__(self) -> _Batch:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.p.stdin:
            self.p.stdin.close()
        try:
            self.p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.p.kill()


def _run_refusals(c: Case, out: Path) -> Result:
    """Each bad setpoint file of `c` given to stewart-controller, which must refuse it before it
    opens the bus: exit code 2, the file's line and the reason in the message."""
    res = Result(c, out=out)
    for k, f in enumerate(c.refusals, 1):
        d = out / f"refusal-{k}"
        cfg = write_rig_variant(d, {**RT, **f.rig})
        traj = d / "traj.csv"
        traj.write_text(f.csv)
        cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        cmd += ["--trajectory", str(traj), "--duration", "8"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        (d / "controller.log").write_text(p.stderr)
        missing = [s for s in f.expect if s not in p.stderr]
        if p.returncode != 2 or missing:
            res.problems.append(
                f"{f.what}: exit code {p.returncode} (expected 2), missing {missing} in "
                f"{p.stderr.strip()[-300:]!r}"
            )
        else:
            res.refused += 1
    return res
