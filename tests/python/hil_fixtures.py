"""Fixtures of the HIL tier (marker `hil`): a python-can bus on the test's vcan interface, a
process runner that always stops what it started, LCM isolated in the VM or network namespace,
and a cyclictest wake-up latency baseline measured in the same run.

HIL tests run only inside the environment of tools/vm/hil-env.sh (the guest of `stewart-hil vm`
or a network namespace); anywhere else they fail and say why, they are never skipped.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest
from stewart_hil.experiments import cyclictest
from stewart_hil.experiments.cyclictest import LatencyBaseline
from stewart_hil.paths import write_rig_variant

IFACE = "vcan0"
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
RCVBUF_BYTES = 64 * 1024 * 1024  # a 10,000-frame burst needs ~10 MB of skb memory: keep margin


def require_hil_env() -> None:
    if os.environ.get("STEWART_HIL_ENV") != "ready":
        pytest.fail(
            "HIL test outside the HIL environment (no STEWART_HIL_ENV=ready): run it with "
            "./hil test, or stewart-hil vm -- python -m pytest -m hil"
        )
    if not Path(f"/sys/class/net/{IFACE}").exists():
        pytest.fail(f"HIL environment without {IFACE}: tools/vm/hil-env.sh did not create it")


@pytest.fixture()
def can_bus() -> Iterator[object]:
    """A python-can SocketCAN bus on vcan0 with a large receive buffer (SO_RCVBUFFORCE)."""
    require_hil_env()
    import can

    bus = can.Bus(interface="socketcan", channel=IFACE, fd=True, receive_own_messages=False)
    sock = bus.socket
    sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF_BYTES)
    got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    assert got >= RCVBUF_BYTES, f"SO_RCVBUFFORCE gave {got} bytes, asked {RCVBUF_BYTES}"
    try:
        yield bus
    finally:
        bus.shutdown()


@dataclass
class Managed:
    name: str
    proc: subprocess.Popen
    out: Path
    err: Path

    def stdout(self) -> str:
        return self.out.read_text()

    def stderr(self) -> str:
        return self.err.read_text()


@dataclass
class ProcessRunner:
    """Starts project executables with captured output; stop_all() always stops them."""

    workdir: Path
    stop_timeout_s: float = 5.0
    procs: list[Managed] = field(default_factory=list)

    def start(self, name: str, argv: list[str]) -> Managed:
        out, err = self.workdir / f"{name}.out", self.workdir / f"{name}.err"
        proc = subprocess.Popen(argv, stdout=out.open("w"), stderr=err.open("w"))
        m = Managed(name, proc, out, err)
        self.procs.append(m)
        return m

    def wait(self, m: Managed, timeout_s: float) -> int:
        try:
            return m.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{m.name} did not finish within {timeout_s} s; stderr: {m.stderr()}")

    def stop_all(self) -> None:
        for m in self.procs:
            if m.proc.poll() is None:
                m.proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + self.stop_timeout_s
        for m in self.procs:
            try:
                m.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                m.proc.kill()
                m.proc.wait()


@pytest.fixture()
def processes(tmp_path: Path) -> Iterator[ProcessRunner]:
    runner = ProcessRunner(tmp_path)
    try:
        yield runner
    finally:
        runner.stop_all()


@pytest.fixture()
def stewart_hil_cli(capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """`stewart-hil ARGS` run in this process: the console script's main() with the sys.argv
    it would have, returning its exit code and what it wrote to file descriptors 1 and 2 (its
    own prints and its children's) as a subprocess.CompletedProcess. The same code as the
    console script but the interpreter's start and imports, which cost the TCG guest 10-15 s a
    process (docs/guest.md) and this process has already paid. The console script as a process
    is what test_hil_run's first test, test_hil_lcm and test_hil_native run."""
    from stewart_hil import cli

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        capfd.readouterr()  # what the test printed before is not the command's
        with monkeypatch.context() as m:
            m.setattr(sys, "argv", ["stewart-hil", *args])
            try:
                rc = cli.main(list(args))
            except SystemExit as e:  # argparse's usage errors and --help
                rc = e.code if isinstance(e.code, int) else int(e.code is not None)
        out, err = capfd.readouterr()
        return subprocess.CompletedProcess(["stewart-hil", *args], rc, out, err)

    return run


@pytest.fixture()
def lcm_url() -> str:
    """The LCM URL of the isolated environment (ttl=0, multicast routed on lo only)."""
    require_hil_env()
    url = os.environ.get("LCM_DEFAULT_URL", "")
    assert url.startswith("udpm://") and url.endswith("ttl=0"), url
    route = subprocess.run(["ip", "route", "show", "224.0.0.0/4"], capture_output=True, text=True)
    assert "dev lo" in route.stdout, f"no multicast route on lo: {route.stdout!r}"
    return url


def parse_cyclictest_histogram(text: str, interval_us: int, loops: int) -> LatencyBaseline:
    """cyclictest's histogram output as a baseline (stewart_hil.cyclictest); test failure if
    it cannot be read."""
    try:
        return cyclictest.parse_histogram(text, interval_us, loops)
    except RuntimeError as e:
        raise AssertionError(str(e)) from e


def measure_cyclictest(interval_us: int = 2000, loops: int = 2500) -> LatencyBaseline:
    """Runs cyclictest once (SCHED_FIFO 80 where permitted, mlockall, histogram)."""
    try:
        return cyclictest.measure(interval_us, loops)
    except RuntimeError as e:
        raise AssertionError(str(e)) from e


@pytest.fixture(scope="session")
def cyclictest_baseline() -> LatencyBaseline:
    """cyclictest at the rig's 500 Hz (2 ms), 5 s, in this same environment and run."""
    require_hil_env()
    return measure_cyclictest(2000, 2500)


def rig_file(tmp_path: Path, **plant: str) -> Path:
    """config/rig.toml with keys replaced (values as TOML text; each key unique in the file)."""
    try:
        return write_rig_variant(tmp_path, plant)
    except ValueError as e:
        raise AssertionError(str(e)) from e


@pytest.fixture()
def monitor():
    """A second socket: sees every frame, the master's included, with kernel timestamps; its
    receive buffer holds a whole test's frames (read at the end)."""
    bus = can.Bus(interface="socketcan", channel=IFACE, fd=True)
    bus.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF_BYTES)
    try:
        yield bus
    finally:
        bus.shutdown()


def read_all(bus: can.BusABC, quiet_s: float = 0.2, max_s: float = 3.0) -> list[can.Message]:
    """What the socket holds, until `quiet_s` passes without a frame or `max_s` in all (a
    running plant keeps sending heartbeats), in kernel-timestamp order: frames sent from
    different CPUs can reach a socket out of order (each CPU's receive backlog is processed on
    its own), while their timestamps are taken on reception by the interface."""
    out = []
    deadline = time.monotonic() + max_s
    while time.monotonic() < deadline and (m := bus.recv(timeout=quiet_s)) is not None:
        out.append(m)
    return sorted(out, key=lambda m: m.timestamp)


def canopen_map_rig_pdos(node: object, tpdo1: tuple[int, ...]) -> None:
    """Maps a `canopen` package node's PDOs as the rig uses them: TPDO1 with the objects of
    `tpdo1`, RPDO1 with the controlword and the target force, both synchronous (type 1), PDO2-4
    invalid. The drive powers on with the predefined connection set (RPDO1 the controlword
    alone, the others event-driven); the package's save() follows CiA 301's procedure (invalid,
    map, valid), and the drive refuses anything else."""
    node.tpdo.read()
    node.rpdo.read()
    node.tpdo[1].clear()
    for index in tpdo1:
        node.tpdo[1].add_variable(index)
    node.tpdo[1].trans_type = 1
    node.tpdo[1].enabled = True
    node.rpdo[1].clear()
    node.rpdo[1].add_variable(0x6040)
    node.rpdo[1].add_variable(0x6071)
    node.rpdo[1].trans_type = 1
    node.rpdo[1].enabled = True
    for k in (2, 3, 4):
        node.tpdo[k].enabled = False
        node.rpdo[k].enabled = False
    node.tpdo.save()
    node.rpdo.save()
