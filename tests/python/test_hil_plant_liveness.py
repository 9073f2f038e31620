"""HIL test of the plant's communication liveness with an independent CANopen master.

A real drive answers SDO and produces its heartbeat whatever its mechanics are doing. This test
is a master written from CiA 301/402 with the `canopen` package (not the rig's master): it boots
the six drives of a realtime `stewart-plant`, configures them by SDO, enables them over RPDO1 at
50 Hz, quick stops them, enables them again, stops SYNC (the drives' SYNC watchdog stops them and
their brakes close) and ends the plant with SIGINT. Throughout, it reads 0x6041 by SDO and a
second socket records every frame with its kernel timestamp, `cangen` in the same guest being the
witness of how much time the guest itself lost. It asserts:

- every producer heartbeat gap is at most 2 producer times plus the witness's own excess gap;
- every SDO request is answered within its timeout, in every NMT state with an SDO server
  (pre-operational, operational) and every CiA 402 state the run passes through;
- SIGINT ends the plant within 1 s, with its JSON summary.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
import pytest
from conftest import project_binary
from hil_fixtures import IFACE, canopen_map_rig_pdos, read_all, rig_file
from mini_master import state_of
from stewart_hil import model
from stewart_hil.paths import ROOT

pytestmark = pytest.mark.hil

NODES = range(1, 7)
PERIOD_US = 50_000  # 0x1006 written to every drive: 20 Hz, a pace the package holds in the guest
HEARTBEAT_MS = 50  # 0x1017 written to every drive
SDO_TIMEOUT_S = 0.3  # the master's SDO timeout (each request, one after another)
WITNESS_ID, WITNESS_GAP_MS = 0x7F0, 10  # cangen's frames: an ID no CANopen service uses here
SIGINT_LIMIT_S = 1.0
RATED_N = 500.0  # config/rig.toml drive.rated_force_N (0x6076)


# A plant that stopped answering fails the test at once (after these many unanswered
# requests), with what it got so far, instead of running the sequence out on timeouts.
MAX_UNANSWERED = 3


class SdoLog:
    """Every SDO request of the run: (node, index, NMT state, CiA 402 state, answer time [s] or
    None for no answer within SDO_TIMEOUT_S)."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, int, str, str, float | None]] = []

    def _missed(self, row: tuple[int, int, str, str, float | None]) -> None:
        self.rows.append(row)
        if len(self.unanswered()) >= MAX_UNANSWERED:
            raise AssertionError(
                f"{MAX_UNANSWERED} SDO requests without an answer in {SDO_TIMEOUT_S} s: "
                f"{self.unanswered()} (of {len(self.rows)} requests)"
            )

    def upload(self, node, index: int, nmt: str) -> int | None:
        import canopen

        t0 = time.monotonic()
        try:
            value = node.sdo.upload(index, 0)
        except canopen.SdoCommunicationError:
            self._missed((node.id, index, nmt, "?", None))
            return None
        raw = int.from_bytes(value, "little")
        cia = state_of(raw) if index == 0x6041 else "-"
        self.rows.append((node.id, index, nmt, cia, time.monotonic() - t0))
        return raw

    def download(self, node, index: int, value: int, size: int, nmt: str) -> None:
        import canopen

        t0 = time.monotonic()
        try:
            node.sdo.download(index, 0, value.to_bytes(size, "little"))
        except canopen.SdoCommunicationError:
            self._missed((node.id, index, nmt, "-", None))
            return
        self.rows.append((node.id, index, nmt, "-", time.monotonic() - t0))

    def unanswered(self) -> list[tuple[int, int, str, str, float | None]]:
        return [r for r in self.rows if r[4] is None]


def max_gap_ms(times: list[float]) -> float:
    """The longest gap between consecutive times [ms]; infinite with fewer than two."""
    return float(np.diff(np.asarray(times)).max()) * 1e3 if len(times) > 1 else np.inf


@pytest.mark.timeout(300)
def test_plant_answers_sdo_and_beats_in_every_state(processes, monitor, tmp_path):
    import canopen

    cfg = rig_file(tmp_path, substep_s="1.0e-3")
    witness = subprocess.Popen(
        ["cangen", IFACE, "-g", str(WITNESS_GAP_MS), "-I", f"{WITNESS_ID:X}", "-L", "8"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    net = canopen.Network()
    net.connect(interface="socketcan", channel=IFACE)
    sdo = SdoLog()
    try:
        nodes = [net.add_node(n, str(ROOT / "can_protocol" / "drive.eds")) for n in NODES]
        for node in nodes:
            node.sdo.RESPONSE_TIMEOUT = SDO_TIMEOUT_S
            # The package counts attempts, not retries: 1 sends once and raises on its timeout
            # (0 would retry for ever).
            node.sdo.MAX_RETRIES = 1
        booted: set[int] = set()
        for n in NODES:
            net.subscribe(0x700 + n, lambda cob, data, _t: data[0] == 0 and booted.add(cob - 0x700))
        plant = processes.start(
            "plant",
            [str(project_binary("stewart-plant")), "--can", IFACE, "--config", str(cfg)],
        )
        deadline = time.monotonic() + 10.0
        while booted != set(NODES) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert booted == set(NODES), f"power-on boot-ups: {sorted(booted)}; {plant.stderr()}"
        # NMT reset communication (all nodes), and the six boot-ups it brings.
        booted.clear()
        net.nmt.send_command(0x82)
        deadline = time.monotonic() + 5.0
        while booted != set(NODES) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert booted == set(NODES), f"boot-ups after reset communication: {sorted(booted)}"
        for node in nodes:
            sdo.download(node, 0x6060, 10, 1, "pre-operational")
            sdo.download(node, 0x1006, PERIOD_US, 4, "pre-operational")
            sdo.download(node, 0x1017, HEARTBEAT_MS, 2, "pre-operational")
            sdo.upload(node, 0x6041, "pre-operational")
        assert not sdo.unanswered(), f"SDO not answered in pre-operational: {sdo.unanswered()}"
        for node in nodes:
            canopen_map_rig_pdos(node, (0x6041, 0x6064))
        f = model.statics(model.params()["home"])["f"]
        torque = {n: int(round(f[n - 1] / RATED_N * 1000.0)) for n in NODES}
        t_start = time.time()  # kernel timestamps are CLOCK_REALTIME
        net.nmt.send_command(0x01)  # NMT start, all nodes
        counter = iter(range(10**6))
        seen_states: set[str] = set()
        tick = time.monotonic()

        def cycles(cw: int, n: int) -> None:
            """n SYNCs on 50 ms deadlines, RPDO1 with `cw` and the statics' torques after each,
            and one SDO read of 0x6041 per cycle (the nodes in turn)."""
            nonlocal tick
            for _ in range(n):
                k = next(counter)
                net.sync.transmit(k % 240 + 1)  # 0x1019 = 240: SYNC carries a counter
                for node in nodes:
                    node.rpdo[1]["Controlword"].raw = cw
                    node.rpdo[1]["Target torque"].raw = torque[node.id]
                    node.rpdo[1].transmit()
                sw = sdo.upload(nodes[k % 6], 0x6041, "operational")
                if sw is not None:
                    seen_states.add(state_of(sw))
                tick += PERIOD_US * 1e-6
                time.sleep(max(0.0, tick - time.monotonic()))

        cycles(0x06, 2)
        cycles(0x07, 2)
        cycles(0x0F, 20)  # operation enabled: the platform is released
        cycles(0x02, 10)  # quick stop: the ramp, the brakes close, switch on disabled
        cycles(0x06, 2)
        cycles(0x07, 2)
        cycles(0x0F, 20)
        # SYNC stops: the drives' SYNC watchdog (3 periods) quick stops them. Every node's
        # statusword by SDO, one after another, for 2 s.
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            for node in nodes:
                sw = sdo.upload(node, 0x6041, "operational")
                if sw is not None:
                    seen_states.add(state_of(sw))
        t_sigint = time.time()
        plant.proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            plant.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        took_s = time.monotonic() - t0
    finally:
        net.disconnect()
        witness.send_signal(signal.SIGINT)
        witness.wait(timeout=5.0)
    frames = read_all(monitor)
    hb = {n: [m.timestamp for m in frames if m.arbitration_id == 0x700 + n] for n in NODES}
    wit = [m.timestamp for m in frames if m.arbitration_id == WITNESS_ID]
    window = [t_start, t_sigint]

    def within(ts: list[float]) -> list[float]:
        return [t for t in ts if window[0] <= t <= window[1]]

    wit_gap_ms = max_gap_ms(within(wit))
    excess_ms = max(0.0, wit_gap_ms - WITNESS_GAP_MS)
    # CiA 301: the consumer declares a producer lost after its consumer time, which a master
    # sets above the producer time (typically 1.5-2x). Two producer times plus what the guest
    # itself lost (the witness's longest gap beyond its own 10 ms) is what a live drive keeps.
    bound_ms = 2 * HEARTBEAT_MS + excess_ms
    hb_gap_ms = {n: max_gap_ms(within(hb[n])) for n in NODES}
    answered = [r[4] for r in sdo.rows if r[4] is not None]
    out = plant.stdout().strip().splitlines()
    summary = json.loads(out[-1]) if out else {}
    loop = summary.get("loop", {})
    print(
        f"plant loop: busy p99 {loop.get('busy_p99_ms')} ms, max {loop.get('busy_max_ms')} ms, "
        f"longest pass {loop.get('max_pass')}; slips {summary.get('realtime_slips')} "
        f"({summary.get('realtime_slipped_s')} s), overrun episodes "
        f"{summary.get('overrun_episodes')}, SYNCs sampled behind "
        f"{summary.get('syncs_sampled_behind')}"
    )
    print(
        f"heartbeat gap max [ms]: {', '.join(f'{n}: {g:.1f}' for n, g in hb_gap_ms.items())}; "
        f"witness max gap {wit_gap_ms:.1f} ms, bound {bound_ms:.1f} ms; SDO {len(sdo.rows)} "
        f"requests, answer p50 {np.median(answered) * 1e3:.1f} ms, max "
        f"{max(answered) * 1e3:.1f} ms, unanswered {len(sdo.unanswered())}; states "
        f"{sorted(seen_states)}; SIGINT to exit {took_s:.2f} s"
    )
    assert len(within(wit)) > 100, (
        f"the witness sent {len(within(wit))} frames; cangen: {witness.stderr.read().decode()}"
    )
    assert not sdo.unanswered(), f"SDO requests without answer in {SDO_TIMEOUT_S} s: " + str(
        sdo.unanswered()[:10]
    )
    # The states the sequence passes through, each seen by an answered SDO.
    assert {"switch on disabled", "operation enabled", "quick stop active"} <= seen_states
    late = {n: g for n, g in hb_gap_ms.items() if g > bound_ms}
    assert not late, f"heartbeat gaps over {bound_ms:.1f} ms: {late}"
    assert took_s <= SIGINT_LIMIT_S, f"SIGINT to exit took {took_s:.2f} s"
    assert summary.get("syncs", 0) > 0, f"no JSON summary after SIGINT: {plant.stderr()}"
