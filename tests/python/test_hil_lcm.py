"""The rig's LCM record on vcan: the raw frames that stewart-can2lcm bridged into a run's log are
the frames an independent python-can monitor saw on the same bus (count, content and kernel
timestamps), with zero kernel drops on both sockets; the log's candump export replays with
canplayer to the same frames; lcm-logplayer reproduces the logged telemetry."""

from __future__ import annotations

import errno
import os
import socket
import struct
import subprocess
import sys
import time

import can
import pytest
from hil_fixtures import IFACE, RCVBUF_BYTES, SO_RCVBUFFORCE, require_hil_env
from stewart_hil.logs import report
from stewart_hil.rig.processes import LCM_URL, _settle, _stop, lcm_tool, start_logger

pytestmark = pytest.mark.hil

SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
CANFD_MTU = 72


class DropCountingMonitor:
    """A python-can bus whose socket also reports the kernel's drop count (SO_RXQ_OVFL): read
    here with recvmsg, so every frame's kernel timestamp [ns] and the drops are exact."""

    def __init__(self) -> None:
        self.bus = can.Bus(interface="socketcan", channel=IFACE, fd=True)
        self.sock = self.bus.socket
        self.sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF_BYTES)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.drops = 0

    def drain(self, quiet_s: float = 0.3) -> list[tuple[int, int, bytes]]:
        """Every queued frame as (kernel time [ns], can_id with flags, data), until quiet."""
        out = []
        self.sock.settimeout(quiet_s)
        while True:
            try:
                raw, anc, _, _ = self.sock.recvmsg(CANFD_MTU, 1024)
            except TimeoutError:
                return out
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return out
                raise
            can_id, length = struct.unpack_from("=IB", raw)
            ts = 0
            for level, kind, data in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("=qq", data[:16])
                    ts = sec * 1_000_000_000 + nsec
                elif level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL:
                    self.drops = struct.unpack("=I", data[:4])[0]
            out.append((ts, can_id, bytes(raw[8 : 8 + length])))

    def close(self) -> None:
        self.bus.shutdown()


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    """One short lockstep rig run (stewart-hil run) with the monitor open before it and read
    after it: the bus is quiet before the bridge starts and after it stops (run order)."""
    require_hil_env()
    out = tmp_path_factory.mktemp("lcm") / "run"
    mon = DropCountingMonitor()
    try:
        cmd = [sys.executable, "-m", "stewart_hil.cli", "run", "--clock", "lockstep"]
        cmd += ["--duration", "0.3", "--out", str(out), "--no-plots"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
        assert r.returncode == 0, r.stdout + r.stderr
        seen = mon.drain()
        drops = mon.drops
    finally:
        mon.close()
    return out, seen, drops, r.stdout


def test_the_log_holds_every_frame_the_monitor_saw(logged_run):
    out, seen, monitor_drops, stdout = logged_run
    s = report.read_log(out / "rig.lcmlog")
    fr = s.frames
    assert fr is not None and not s.damage
    assert monitor_drops == 0 and fr.kernel_drops == 0 and fr.own_drops == 0
    assert fr.lost_frames == 0 and fr.lost_messages == 0
    # A boot (SDOs of six drives), 0.3 s at 500 Hz (13 frames per cycle) and the safe stop.
    assert fr.n > 150 * 13, fr.n
    assert fr.n == len(seen), (fr.n, len(seen))
    # Both sockets got each frame's one kernel timestamp: compare content and time exactly.
    logged = sorted((int(fr.ts_ns[i]), int(fr.cob_id[i]) & 0x7FF, fr.data[i]) for i in range(fr.n))
    mine = sorted((ts, cid & 0x7FF, data) for ts, cid, data in seen)
    assert logged == mine
    assert f"bus in the log: {fr.n} of {fr.n} frames bridged" in stdout


def test_the_candump_export_replays_to_the_same_frames(logged_run, tmp_path):
    out = logged_run[0]
    dump = tmp_path / "run.log"
    lines = report.export(out / "rig.lcmlog", None, dump)
    s = report.read_log(out / "rig.lcmlog")
    assert any(f"{s.frames.n} frames" in line for line in lines), lines
    mon = DropCountingMonitor()
    try:
        # -t: no gaps between frames (the test's time), -I: the file; vcan0=vcan0: same name.
        r = subprocess.run(
            ["canplayer", "-t", "-I", str(dump), f"{IFACE}={IFACE}"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        replayed = mon.drain()
        assert mon.drops == 0
    finally:
        mon.close()
    order = sorted(range(s.frames.n), key=lambda i: (s.frames.ts_ns[i], s.frames.seq[i]))
    want = [(int(s.frames.cob_id[i]), s.frames.data[i]) for i in order]
    assert [(cid & 0x7FF, data) for _, cid, data in replayed] == want


def test_logplayer_reproduces_the_logged_telemetry(logged_run, tmp_path):
    out = logged_run[0]
    original = out / "rig.lcmlog"
    copy = tmp_path / "replayed.lcmlog"
    logger = start_logger(copy, LCM_URL)  # publishes probes until it is subscribed
    try:
        # At the recorded pace (-s 1): at 4x the replay lost runs of consecutive messages in the
        # guest (6 cycles once in 6 full runs, one message once before), a burst the logger's
        # socket did not take while the guest froze; the check below stays exact.
        r = subprocess.run(
            [str(lcm_tool("lcm-logplayer")), "-s", "1", f"--lcm-url={LCM_URL}", str(original)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        time.sleep(0.3)
        _settle(copy, quiet_s=1.0)
    finally:
        _stop(logger)
    a, b = report.read_log(original), report.read_log(copy)
    assert list(b.cycle) == list(a.cycle) and (b.L == a.L).all() and (b.f_cmd == a.f_cmd).all()
    assert b.truth_t_s.size == a.truth_t_s.size and b.frames.n == a.frames.n
