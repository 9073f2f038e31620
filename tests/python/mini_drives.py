"""Six minimal CiA 402 drives written from can_protocol/spec.md with python-can and struct only
(none of the plant's code): boot-up on NMT reset, an expedited SDO server over a dict, the
heartbeat producer (0x1017), NMT start/stop/pre-operational, TPDO1 at SYNC (statusword and a
fixed position), RPDO1 applied at the next SYNC with a five-state power machine. Every frame
received is kept with its kernel timestamp, so a test can check what the master sent and when,
and for each SYNC when its answers had left, so a test can tell the drives' lateness from the
master's.
`readback_override` makes one object read back a different value (a disagreeing drive).

A SYNC is answered before anything else is done with it (see MiniDrives._sync): in the TCG guest,
building six answers and sending them through python-can took 5-8 ms at the median and more than
the master's 16 ms budget in the tail (GUEST_RT_SLOW_PEER, docs/timing.md), and the drives'
lateness, not the master, decided how many cycles of a run were undisturbed."""

from __future__ import annotations

import os
import struct
import threading
import time
from dataclasses import dataclass, field

import can
from can.interfaces.socketcan.socketcan import build_can_frame

NODES = range(1, 7)
MASTER = 127
# CiA 402 statuswords (spec.md): switch on disabled, ready, switched on, enabled, quick stop.
SW = {"disabled": 0x0240, "ready": 0x0221, "on": 0x0223, "enabled": 0x0237, "qs": 0x0217}


@dataclass
class Drive:
    node: int
    position: int  # 0x6064 reported at every SYNC [increments]
    od: dict[tuple[int, int], int] = field(default_factory=dict)
    nmt: int = 0x00  # boot-up
    state: str = "disabled"
    pending: tuple[int, int] | None = None  # (controlword, target force) for the next SYNC
    target_force: int = 0
    controlwords: list[int] = field(default_factory=list)  # as applied at SYNC
    forces: list[int] = field(default_factory=list)  # target force applied at each SYNC
    next_heartbeat: float = 0.0
    # TPDO1 (statusword, 0x6064) as struct can_frame bytes, one per power state: the position is
    # fixed, so the answer to a SYNC is built once, not in the interpreter at every SYNC.
    tpdo1: dict[str, bytes] = field(default_factory=dict)


class MiniDrives:
    """The six drives on one python-can bus, served by one thread."""

    def __init__(
        self,
        bus: can.BusABC,
        positions: list[int],
        readback_override: tuple[int, int, int, int] | None = None,
    ) -> None:
        self.bus = bus
        self.drives = {n: Drive(n, positions[n - 1]) for n in NODES}
        for d in self.drives.values():
            d.tpdo1 = {
                state: build_can_frame(
                    can.Message(
                        arbitration_id=0x180 + d.node,
                        data=struct.pack("<Hi", sw, d.position),
                        is_extended_id=False,
                    )
                )
                for state, sw in SW.items()
            }
        self.readback_override = readback_override  # (node, index, sub, value)
        self.frames: list[can.Message] = []
        self.syncs: list[tuple[float, int]] = []  # (kernel timestamp, counter)
        self.answered_ns: list[int] = []  # per SYNC: when its TPDO1s had left (-1: none sent)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> MiniDrives:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        # The thread serves what is queued before it stops (see _run): in the guest a late Python
        # thread can be many cycles behind the master, whose last frames are already in the
        # socket's queue when the master exits: stopping at once can cut a dozen SYNCs off the
        # record. The queue holds at most the receive buffer, a few
        # thousand frames at about 1 ms each in the guest: 60 s is ample, and an unfinished
        # drain fails here rather than as a wrong count later.
        self._stop.set()
        self._thread.join(timeout=60)
        assert not self._thread.is_alive(), "mini drives: the receive queue did not drain in 60 s"

    def _send(self, cob: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def _send_frames(self, frames: list[bytes]) -> None:
        """Writes prepared frames straight to the bus's socket: python-can's send() logs, reads
        the clock and selects for each frame, which in the TCG guest cost more than the write.
        A full transmit queue raises, as send() would."""
        sock = self.bus.socket  # type: ignore[attr-defined]  # SocketcanBus (hil_fixtures)
        for frame in frames:
            try:
                sock.send(frame)
            except OSError as e:
                raise can.CanOperationError(f"mini drives: TPDO1 not sent: {e.strerror}") from e

    def _boot(self, d: Drive) -> None:
        d.nmt, d.state, d.pending = 0x7F, "disabled", None  # pre-operational after boot-up
        self._send(0x700 + d.node, bytes([0x00]))

    def _run(self) -> None:
        _prioritise_thread()
        while True:
            msg = self.bus.recv(timeout=0.005)
            if msg is None and self._stop.is_set():
                break  # stopped, and the queue is empty: every frame sent before is recorded
            if msg is not None and not msg.is_error_frame:
                self.frames.append(msg)
                cob = msg.arbitration_id
                if cob == 0x080:
                    self._sync(msg)
                elif cob == 0x000 and len(msg.data) == 2:
                    self._nmt(msg.data[0], msg.data[1])
                elif 0x201 <= cob <= 0x206 and len(msg.data) == 4:
                    cw, force = struct.unpack("<Hh", bytes(msg.data))
                    self.drives[cob - 0x200].pending = (cw, force)
                elif 0x601 <= cob <= 0x606 and len(msg.data) == 8:
                    self._sdo(self.drives[cob - 0x600], bytes(msg.data))
            # The heartbeats after the frame: a 100 ms producer may leave a frame's handling late,
            # the TPDO1 a SYNC asks for may not.
            now = time.monotonic()
            for d in self.drives.values():
                period_ms = d.od.get((0x1017, 0), 0)
                if d.nmt != 0x00 and period_ms and now >= d.next_heartbeat:
                    self._send(0x700 + d.node, bytes([d.nmt]))
                    d.next_heartbeat = now + period_ms / 1000.0

    def _nmt(self, cmd: int, node: int) -> None:
        for d in self.drives.values():
            if node not in (0, d.node):
                continue
            if cmd in (0x81, 0x82):
                self._boot(d)
            elif cmd == 0x01:
                d.nmt = 0x05
            elif cmd == 0x02:
                d.nmt = 0x04
            elif cmd == 0x80:
                d.nmt = 0x7F

    def _sync(self, msg: can.Message) -> None:
        # The RPDO1 received since the last SYNC takes effect now; then the six answers leave in
        # one go, and only then is the SYNC recorded: the master waits for the TPDO1s, not for
        # the test's record of them.
        operational = [d for d in self.drives.values() if d.nmt == 0x05]
        for d in operational:
            if d.pending is not None:
                cw, d.target_force = d.pending
                d.pending = None
                d.controlwords.append(cw)
                d.state = _next_state(d.state, cw)
        self._send_frames([d.tpdo1[d.state] for d in operational])
        # CLOCK_MONOTONIC, the master's clock (its CSV's sync_ns), read after the last send
        # returned: no earlier than any of the six answers reached the master's socket.
        self.answered_ns.append(time.monotonic_ns() if operational else -1)
        self.syncs.append((msg.timestamp, msg.data[0] if msg.data else -1))
        for d in operational:
            d.forces.append(d.target_force if d.state == "enabled" else 0)

    def _sdo(self, d: Drive, data: bytes) -> None:
        ccs = data[0] >> 5
        index, sub = struct.unpack_from("<HB", data, 1)
        if ccs == 1:  # expedited download: size from bits 2..3 when bit 0 is set
            n = 4 - ((data[0] >> 2) & 3) if data[0] & 1 else 4
            d.od[(index, sub)] = int.from_bytes(data[4 : 4 + n], "little")
            self._send(0x580 + d.node, bytes([0x60]) + data[1:4] + bytes(4))
        elif ccs == 2:  # upload
            value = d.od.get((index, sub))
            o = self.readback_override
            if o and (d.node, index, sub) == o[:3]:
                value = o[3]
            if value is None:  # 0x06020000: object does not exist
                self._send(
                    0x580 + d.node, bytes([0x80]) + data[1:4] + struct.pack("<I", 0x06020000)
                )
            else:
                self._send(0x580 + d.node, bytes([0x43]) + data[1:4] + struct.pack("<I", value))


# The drives' thread at the highest nice level, not SCHED_FIFO: ahead of pytest's own thread and
# the guest's housekeeping, and always behind the controller (SCHED_FIFO 80, firmware/linux).
# Made SCHED_FIFO 70, it shares the kernel's real-time throttling (sched_rt_runtime_us) with the
# controller, and at boot it answers SDOs as fast as it can: in the one of 23 unshared guest runs
# with it where the controller woke 154 ms late (in its second cycle, just after the boot), that
# was not ruled out as the cause.
DRIVE_THREAD_NICE = -20


def _prioritise_thread() -> None:
    """Gives the calling thread (Linux: nice is per thread) DRIVE_THREAD_NICE where allowed.
    Not allowed (no CAP_SYS_NICE), the drives run as before, only later to answer."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), DRIVE_THREAD_NICE)
    except PermissionError:
        pass


def _next_state(state: str, cw: int) -> str:
    """The enable path of the CiA 402 machine and its quick stop (spec.md)."""
    if cw & 0x0002 == 0:  # disable voltage
        return "disabled"
    if cw & 0x0004 == 0:  # quick stop
        return "qs" if state == "enabled" else "disabled"
    low = cw & 0x000F
    if low == 0x6:
        return "ready"
    if low == 0x7 and state in ("ready", "on"):
        return "on"
    if low == 0xF and state in ("on", "enabled"):
        return "enabled"
    return state
