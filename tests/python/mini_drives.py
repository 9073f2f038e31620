"""Six minimal CiA 402 drives written from can_protocol/spec.md with python-can and struct only
(none of the plant's code): boot-up on NMT reset, an expedited SDO server over a dict, the
heartbeat producer (0x1017), NMT start/stop/pre-operational, TPDO1 at SYNC (statusword and a
fixed position), RPDO1 applied at the next SYNC with a five-state power machine. Every frame
received is kept with its kernel timestamp, so a test can check what the master sent and when.
`readback_override` makes one object read back a different value (a disagreeing drive)."""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass, field

import can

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
        self.readback_override = readback_override  # (node, index, sub, value)
        self.frames: list[can.Message] = []
        self.syncs: list[tuple[float, int]] = []  # (kernel timestamp, counter)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> MiniDrives:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        # The thread serves what is queued before it stops (see _run): in the guest a late Python
        # thread can be many cycles behind the master, whose last frames are already in the
        # socket's queue when the master exits. Stopping at once cut 12 of a run's 244 SYNCs off
        # the record (CI, 2026-12-17). The queue holds at most the receive buffer, a few
        # thousand frames at about 1 ms each in the guest: 60 s is ample, and an unfinished
        # drain fails here rather than as a wrong count later.
        self._stop.set()
        self._thread.join(timeout=60)
        assert not self._thread.is_alive(), "mini drives: the receive queue did not drain in 60 s"

    def _send(self, cob: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def _boot(self, d: Drive) -> None:
        d.nmt, d.state, d.pending = 0x7F, "disabled", None  # pre-operational after boot-up
        self._send(0x700 + d.node, bytes([0x00]))

    def _run(self) -> None:
        while True:
            msg = self.bus.recv(timeout=0.005)
            if msg is None and self._stop.is_set():
                break  # stopped, and the queue is empty: every frame sent before is recorded
            now = time.monotonic()
            for d in self.drives.values():
                period_ms = d.od.get((0x1017, 0), 0)
                if d.nmt != 0x00 and period_ms and now >= d.next_heartbeat:
                    self._send(0x700 + d.node, bytes([d.nmt]))
                    d.next_heartbeat = now + period_ms / 1000.0
            if msg is None or msg.is_error_frame:
                continue
            self.frames.append(msg)
            cob = msg.arbitration_id
            if cob == 0x000 and len(msg.data) == 2:
                self._nmt(msg.data[0], msg.data[1])
            elif cob == 0x080:
                self._sync(msg)
            elif 0x201 <= cob <= 0x206 and len(msg.data) == 4:
                cw, force = struct.unpack("<Hh", bytes(msg.data))
                self.drives[cob - 0x200].pending = (cw, force)
            elif 0x601 <= cob <= 0x606 and len(msg.data) == 8:
                self._sdo(self.drives[cob - 0x600], bytes(msg.data))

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
        self.syncs.append((msg.timestamp, msg.data[0] if msg.data else -1))
        for d in self.drives.values():
            if d.nmt != 0x05:
                continue
            if d.pending is not None:
                cw, d.target_force = d.pending
                d.pending = None
                d.controlwords.append(cw)
                d.state = _next_state(d.state, cw)
            d.forces.append(d.target_force if d.state == "enabled" else 0)
            self._send(0x180 + d.node, struct.pack("<Hi", SW[d.state], d.position))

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
