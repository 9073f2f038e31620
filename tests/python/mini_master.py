"""A minimal CANopen master written from can_protocol/spec.md with python-can and struct only
(none of the rig's C++ or its Python codec): NMT, expedited SDO client, SYNC, RPDO1, the
master's heartbeat, and a frame log that keeps every received frame with its kernel timestamp.
The HIL tests of the plant (and later of the controller's peers) use it as the bus master."""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

NMT_START, NMT_STOP, NMT_PREOP, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82
MASTER = 127
NODES = range(1, 7)


class SdoAbort(Exception):
    def __init__(self, node: int, index: int, sub: int, code: int) -> None:
        super().__init__(f"node {node} 0x{index:04X}:{sub} aborted 0x{code:08X}")
        self.code = code


@dataclass
class Tpdo1:
    node: int
    statusword: int
    position: int
    t: float  # kernel receive time [s]


class MiniMaster:
    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.log: list[can.Message] = []
        self.counter = 0
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None

    # -- receiving ---------------------------------------------------------------------------
    def pump(self, timeout_s: float = 0.0) -> can.Message | None:
        """Reads one frame into the log (None on timeout)."""
        m = self.bus.recv(timeout=timeout_s)
        if m is not None and not m.is_error_frame:
            self.log.append(m)
        return m

    def wait_for(
        self, pred: Callable[[can.Message], bool], timeout_s: float, what: str
    ) -> can.Message:
        """The first frame (read from now on) for which pred holds; AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.pump(max(0.0, deadline - time.monotonic()))
            if m is not None and pred(m):
                return m
        raise AssertionError(f"no {what} within {timeout_s} s")

    def drain(self, quiet_s: float = 0.05) -> None:
        while self.pump(quiet_s) is not None:
            pass

    # -- sending -----------------------------------------------------------------------------
    def send(self, cob_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))

    def nmt(self, command: int, node: int = 0) -> None:
        self.send(0x000, bytes([command, node]))

    def sync(self) -> None:
        self.counter = self.counter % 240 + 1
        self.send(0x080, bytes([self.counter]))

    def rpdo(self, node: int, controlword: int, force_per_mille: int = 0) -> None:
        self.send(0x200 + node, struct.pack("<Hh", controlword, force_per_mille))

    def heartbeat(self, state: int = 0x05) -> None:
        self.send(0x700 + MASTER, bytes([state]))

    def start_heartbeat(self, period_s: float) -> None:
        """The master's heartbeat from a thread (python-can's send is thread-safe)."""

        def run() -> None:
            while not self._hb_stop.wait(period_s):
                self.heartbeat()

        self.heartbeat()
        self._hb_stop.clear()
        self._hb_thread = threading.Thread(target=run, daemon=True)
        self._hb_thread.start()

    def stop_heartbeat(self) -> float:
        """Stops the heartbeat thread; returns the monotonic time it stopped at."""
        self._hb_stop.set()
        if self._hb_thread:
            self._hb_thread.join()
        return time.monotonic()

    # -- SDO ---------------------------------------------------------------------------------
    def _sdo(self, node: int, request: bytes, timeout_s: float) -> bytes:
        self.send(0x600 + node, request)
        m = self.wait_for(lambda m: m.arbitration_id == 0x580 + node, timeout_s, "SDO response")
        data = bytes(m.data)
        index, sub = struct.unpack_from("<HB", data, 1)
        if data[0] == 0x80:
            raise SdoAbort(node, index, sub, struct.unpack_from("<I", data, 4)[0])
        return data

    def sdo_read(self, node: int, index: int, sub: int = 0, timeout_s: float = 1.0) -> int:
        data = self._sdo(node, struct.pack("<BHB4x", 0x40, index, sub), timeout_s)
        assert data[0] in (0x43, 0x47, 0x4B, 0x4F), f"not an expedited upload reply: {data.hex()}"
        n = 4 - ((data[0] >> 2) & 0x3)
        return int.from_bytes(data[4 : 4 + n], "little")

    def sdo_write(
        self, node: int, index: int, sub: int, value: int, size: int, timeout_s: float = 1.0
    ) -> None:
        cs = {4: 0x23, 3: 0x27, 2: 0x2B, 1: 0x2F}[size]
        payload = (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little").ljust(4, b"\0")
        data = self._sdo(node, struct.pack("<BHB", cs, index, sub) + payload, timeout_s)
        assert data[0] == 0x60, f"not a download ack: {data.hex()}"

    # -- cycles ------------------------------------------------------------------------------
    def configure_pdos(self, node: int) -> None:
        """The rig's PDOs by the CiA 301 procedure, as stewart-controller's master writes them
        (can_protocol/spec.md "Boot sequence"): the drives power on with the predefined
        connection set and refuse mapping writes to a valid PDO."""
        invalid = 0x80000000
        for comm, cob, entries in (
            (0x1400, 0x200, (0x60400010, 0x60710010)),
            (0x1800, 0x180, (0x60410010, 0x60640020)),
        ):
            self.sdo_write(node, comm, 1, invalid | (cob + node), 4)
            self.sdo_write(node, comm, 2, 1, 1)
            self.sdo_write(node, comm + 0x200, 0, 0, 1)
            for sub, entry in enumerate(entries, start=1):
                self.sdo_write(node, comm + 0x200, sub, entry, 4)
            self.sdo_write(node, comm + 0x200, 0, len(entries), 1)
            self.sdo_write(node, comm, 1, cob + node, 4)
        for k in (1, 2, 3):
            self.sdo_write(node, 0x1400 + k, 1, invalid | (0x200 + 0x100 * k + node), 4)
            self.sdo_write(node, 0x1800 + k, 1, invalid | (0x180 + 0x100 * k + node), 4)

    def boot(self, timeout_s: float = 10.0) -> None:
        """Waits for the six boot-up messages (the plant sends them when it starts), then
        configures every drive's PDOs (configure_pdos)."""
        seen: set[int] = set()
        deadline = time.monotonic() + timeout_s
        while seen != set(NODES):
            left = deadline - time.monotonic()
            assert left > 0, f"boot-up of nodes {sorted(set(NODES) - seen)} missing"
            m = self.pump(left)
            if m is not None and 0x701 <= m.arbitration_id <= 0x706 and m.data[0] == 0x00:
                seen.add(m.arbitration_id - 0x700)
        for n in NODES:
            self.configure_pdos(n)

    def cycle(
        self,
        controlwords: dict[int, int] | int,
        forces: dict[int, int] | None = None,
        timeout_s: float = 5.0,
    ) -> dict[int, Tpdo1]:
        """SYNC, the six TPDO1 it triggers, then RPDO1 to every node (applied at the next SYNC).
        Lockstep: the next SYNC waits for this cycle's TPDOs."""
        self.sync()
        got: dict[int, Tpdo1] = {}
        deadline = time.monotonic() + timeout_s
        while len(got) < 6:
            left = deadline - time.monotonic()
            assert left > 0, f"TPDO1 of nodes {sorted(set(NODES) - set(got))} missing"
            m = self.pump(left)
            if m is not None and 0x181 <= m.arbitration_id <= 0x186 and len(m.data) == 6:
                sw, pos = struct.unpack("<Hi", bytes(m.data))
                node = m.arbitration_id - 0x180
                got[node] = Tpdo1(node, sw, pos, m.timestamp)
        for n in NODES:
            cw = controlwords if isinstance(controlwords, int) else controlwords[n]
            self.rpdo(n, cw, 0 if forces is None else forces[n])
        return got

    def emcys(self, since: int = 0) -> list[tuple[int, int, int, int, float]]:
        """(node, code, register, vendor byte 0, time) of the logged EMCY frames."""
        out = []
        for m in self.log[since:]:
            if 0x081 <= m.arbitration_id <= 0x0FF and len(m.data) == 8:
                code, reg, vendor0 = struct.unpack_from("<HBB", bytes(m.data))
                out.append((m.arbitration_id - 0x80, code, reg, vendor0, m.timestamp))
        return out


def state_of(statusword: int) -> str:
    """CiA 402 state of a statusword (spec.md masks)."""
    for mask, value, name in (
        (0x4F, 0x00, "not ready to switch on"),
        (0x4F, 0x40, "switch on disabled"),
        (0x6F, 0x21, "ready to switch on"),
        (0x6F, 0x23, "switched on"),
        (0x6F, 0x27, "operation enabled"),
        (0x6F, 0x07, "quick stop active"),
        (0x4F, 0x0F, "fault reaction active"),
        (0x4F, 0x08, "fault"),
    ):
        if statusword & mask == value:
            return name
    return "?"
