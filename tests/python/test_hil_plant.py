"""HIL tests of stewart-plant on vcan: a python-can test is the CANopen master (mini_master.py,
written from spec.md alone). Boot-up, SDO reads, writes and aborts, PDO remapping, the enable
sequence, the master-heartbeat and SYNC-loss reactions at their stated times, the platform's
departure from home and its fall compared with `stewart-model simulate`, the TPDO arrival times
with --bus-timing against the analytic frame times, the plant truth on LCM, and the `canopen`
package as an independent master."""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import project_binary
from hil_fixtures import IFACE, canopen_map_rig_pdos, read_all, rig_file
from mini_master import (
    NMT_RESET_COMM,
    NMT_START,
    NODES,
    MiniMaster,
    SdoAbort,
    state_of,
)
from stewart_hil import model
from stewart_hil.paths import ROOT

pytestmark = pytest.mark.hil

ZERO_M, RES_M, RATED_N = 0.35, 1e-7, 500.0  # config/rig.toml: legs.zero_length_m, drive.*
PERIOD_S = 0.002  # lockstep: 0x1006 = 2000 us (the drive's default)
RT_PERIOD_US = 20_000  # realtime tests: 50 Hz, a rate a Python master holds in the guest


class Plant:
    """A running stewart-plant and its boot: a failed start reports the plant's own error."""

    def __init__(self, processes, cfg: Path, *args: str) -> None:
        argv = [str(project_binary("stewart-plant")), "--can", IFACE, "--config", str(cfg), *args]
        self.proc = processes.start("plant", argv)

    def boot(self, master: MiniMaster) -> None:
        try:
            master.boot()
        except AssertionError as e:
            raise AssertionError(f"{e}; plant stderr: {self.proc.stderr()}") from None

    def stdout(self) -> str:
        return self.proc.stdout()


def start_plant(processes, cfg: Path, *args: str) -> Plant:
    return Plant(processes, cfg, *args)


def home_counts() -> np.ndarray:
    L = model.ik(model.params()["home"])["L"]
    return np.round((L - ZERO_M) / RES_M).astype(int)


def holding_per_mille() -> dict[int, int]:
    f = model.statics(model.params()["home"])["f"]
    return {n: int(round(f[n - 1] / RATED_N * 1000.0)) for n in NODES}


@pytest.fixture()
def master(can_bus) -> MiniMaster:
    return MiniMaster(can_bus)


def enable(m: MiniMaster, forces: dict[int, int]) -> dict:
    """The enable sequence of spec.md over RPDO1; returns the TPDOs of the SYNC at which the
    drives are enabled (the plant releases the platform there: t = 0)."""
    for cw in (0x06, 0x07):
        m.cycle(cw, forces)
    tp = m.cycle(0x0F, forces)
    assert {state_of(t.statusword) for t in tp.values()} == {"switched on"}
    tp = m.cycle(0x0F, forces)
    assert {state_of(t.statusword) for t in tp.values()} == {"operation enabled"}
    return tp


def test_boot_up_heartbeat_and_nmt(master, processes, tmp_path):
    plant = start_plant(processes, rig_file(tmp_path))
    plant.boot(master)
    # Pre-operational heartbeats at 0x1017 = 100 ms.
    t0 = time.monotonic()
    beats: dict[int, list[float]] = {n: [] for n in NODES}
    while time.monotonic() - t0 < 0.55:
        msg = master.pump(0.1)
        if msg is not None and 0x701 <= msg.arbitration_id <= 0x706:
            assert msg.data[0] == 0x7F, "pre-operational"
            beats[msg.arbitration_id - 0x700].append(msg.timestamp)
    for n, ts in beats.items():
        assert len(ts) >= 4, f"node {n}: {len(ts)} heartbeats in 0.55 s"
        # The producer period is 100 ms on the plant's clock; the spacing seen here includes
        # the guest's scheduling, so its median (not each) is compared, to 10 %.
        assert np.median(np.diff(ts)) == pytest.approx(0.100, rel=0.1)
    master.nmt(NMT_START)
    # Heartbeats already queued may still say pre-operational; within one period: operational.
    master.wait_for(
        lambda x: x.arbitration_id == 0x701 and x.data[0] == 0x05, 0.25, "operational heartbeat"
    )
    master.nmt(NMT_RESET_COMM, 3)
    master.wait_for(lambda x: x.arbitration_id == 0x703 and x.data[0] == 0x00, 0.5, "boot-up")
    assert plant.proc.proc.poll() is None, plant.proc.stderr()


def test_sdo_reads_writes_and_aborts(master, processes, tmp_path):
    plant = start_plant(processes, rig_file(tmp_path))
    plant.boot(master)
    for n in NODES:
        assert master.sdo_read(n, 0x1000) == 0x00020192
        assert master.sdo_read(n, 0x1800, 1) == 0x180 + n
    master.sdo_write(2, 0x1017, 0, 250, 2)
    assert master.sdo_read(2, 0x1017) == 250
    master.sdo_write(2, 0x6076, 0, 400_000, 4)
    assert master.sdo_read(2, 0x6076) == 400_000
    cases = [
        (lambda: master.sdo_write(2, 0x1000, 0, 1, 4), 0x06010002),  # read-only
        (lambda: master.sdo_read(2, 0x2000), 0x06020000),  # no object
        (lambda: master.sdo_read(2, 0x1016, 7), 0x06090011),  # no subindex
        (lambda: master.sdo_write(2, 0x1017, 0, 5, 4), 0x06070012),  # length too high
        (lambda: master.sdo_write(2, 0x1006, 0, 5, 2), 0x06070013),  # length too low
        # The master's sequence before the CiA 301 procedure: a mapping write to a valid PDO.
        (lambda: master.sdo_write(2, 0x1600, 0, 0, 1), 0x06090030),
        (lambda: master.sdo_write(2, 0x1400, 1, 0x210, 4), 0x06090030),  # valid -> other valid
        (lambda: master.sdo_write(2, 0x6060, 0, 8, 1), 0x06090030),  # only CST (10)
    ]
    for call, code in cases:
        with pytest.raises(SdoAbort) as e:
            call()
        assert e.value.code == code, str(e.value)
    master.nmt(NMT_START)
    with pytest.raises(SdoAbort) as e:
        master.sdo_write(2, 0x1A00, 0, 0, 1)
    assert e.value.code == 0x08000022, "PDO maps are not writable in operational"


def test_pdo_remapping_is_honoured(master, processes, tmp_path):
    plant = start_plant(processes, rig_file(tmp_path, mode='"lockstep"'))
    plant.boot(master)
    for n in NODES:  # TPDO1: position only, on 0x190 + n; TPDO2: statusword + force actual
        master.sdo_write(n, 0x1800, 1, 0x80000180 + n, 4)  # CiA 301: invalid before mapping
        master.sdo_write(n, 0x1A00, 0, 0, 1)
        master.sdo_write(n, 0x1A00, 1, 0x60640020, 4)
        master.sdo_write(n, 0x1A00, 0, 1, 1)
        master.sdo_write(n, 0x1800, 1, 0x190 + n, 4)
        master.sdo_write(n, 0x1801, 2, 1, 1)  # every SYNC (TPDO2 is invalid after boot())
        master.sdo_write(n, 0x1A01, 0, 0, 1)
        master.sdo_write(n, 0x1A01, 1, 0x60410010, 4)
        master.sdo_write(n, 0x1A01, 2, 0x60770010, 4)
        master.sdo_write(n, 0x1A01, 0, 2, 1)
        master.sdo_write(n, 0x1801, 1, 0x280 + n, 4)  # bit 31 clear: valid
    master.nmt(NMT_START)
    home = home_counts()
    for _ in range(3):
        master.sync()
        got = {}
        while len(got) < 12:
            msg = master.wait_for(lambda x: 0x191 <= x.arbitration_id <= 0x286, 5.0, "PDOs")
            got[msg.arbitration_id] = bytes(msg.data)
        for n in NODES:
            assert len(got[0x190 + n]) == 4
            assert struct.unpack("<i", got[0x190 + n])[0] == home[n - 1]
            sw, force = struct.unpack("<Hh", got[0x280 + n])
            assert state_of(sw) == "switch on disabled" and force == 0
    assert not [x for x in master.log if 0x181 <= x.arbitration_id <= 0x186]


def test_enable_sequence_acknowledged_by_the_statusword(master, processes, tmp_path):
    plant = start_plant(processes, rig_file(tmp_path, mode='"lockstep"'))
    plant.boot(master)
    master.nmt(NMT_START)
    seen = []
    for cw in (0x06, 0x07, 0x0F, 0x0F):
        tpdos = master.cycle(cw, holding_per_mille())
        seen.append({state_of(t.statusword) for t in tpdos.values()})
    assert seen == [
        {"switch on disabled"},
        {"ready to switch on"},
        {"switched on"},
        {"operation enabled"},
    ]


def configure_realtime(m: MiniMaster) -> None:
    for n in NODES:
        m.sdo_write(n, 0x1006, 0, RT_PERIOD_US, 4)


def run_realtime_cycles(m: MiniMaster, cycles: int, cw: int, forces: dict[int, int]) -> None:
    """SYNC every 20 ms on absolute deadlines, RPDOs after the TPDOs."""
    t = time.monotonic()
    for _ in range(cycles):
        m.cycle(cw, forces, timeout_s=1.0)
        t += RT_PERIOD_US * 1e-6
        time.sleep(max(0.0, t - time.monotonic()))


def test_master_heartbeat_loss_quick_stops_at_the_consumer_time(
    master, monitor, processes, tmp_path
):
    cfg = rig_file(
        tmp_path, substep_s="1.0e-3", contact_substep_s="1.0e-3", actuator_time_constant_s="0.0"
    )
    start_plant(processes, cfg, "--clock", "realtime").boot(master)
    configure_realtime(master)
    master.start_heartbeat(0.05)  # consumed by the drives with 0x1016:1 = 200 ms
    master.nmt(NMT_START)
    forces = holding_per_mille()
    for cw in (0x06, 0x07, 0x0F):
        run_realtime_cycles(master, 1, cw, forces)
    run_realtime_cycles(master, 5, 0x0F, forces)
    master.stop_heartbeat()
    first = len(master.log)
    run_realtime_cycles(master, 20, 0x0F, forces)  # 0.4 s, SYNC and RPDOs go on
    emcy = [e for e in master.emcys(first) if e[1] == 0x8130]
    assert sorted(e[0] for e in emcy) == list(NODES), master.emcys(first)
    hb = [x.timestamp for x in read_all(monitor) if x.arbitration_id == 0x77F]
    last_hb = hb[-1]
    for node, _code, reg, _v, t in emcy:
        # Not before the consumer time; at the latest one cycle after it (the master sees the
        # reaction in the next TPDO).
        assert t - last_hb >= 0.200, f"node {node} reacted after {t - last_hb:.4f} s"
        assert t - last_hb <= 0.200 + RT_PERIOD_US * 1e-6, f"node {node}: {t - last_hb:.4f} s"
        assert reg & 0x11 == 0x11  # generic + communication error
    states = {
        state_of(msg.data[0] | msg.data[1] << 8)
        for msg in master.log[first:]
        if 0x181 <= msg.arbitration_id <= 0x186
    }
    assert {"quick stop active", "switch on disabled"} <= states, states


def test_sync_loss_quick_stops_at_the_sync_timeout(master, monitor, processes, tmp_path):
    # 10 periods of 20 ms: a margin for a Python master's SYNC jitter in the guest.
    cfg = rig_file(
        tmp_path, substep_s="1.0e-3", contact_substep_s="1.0e-3", sync_timeout_periods="10"
    )
    plant = start_plant(processes, cfg, "--clock", "realtime")
    plant.boot(master)
    configure_realtime(master)
    master.nmt(NMT_START)
    forces = holding_per_mille()
    for cw in (0x06, 0x07, 0x0F):
        run_realtime_cycles(master, 1, cw, forces)
    run_realtime_cycles(master, 5, 0x0F, forces)
    first = len(master.log)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        master.pump(0.05)
    emcy = [e for e in master.emcys(first) if e[1] == 0x8100 and e[3] == 1]
    assert sorted(e[0] for e in emcy) == list(NODES), master.emcys(first)
    syncs = [x.timestamp for x in read_all(monitor) if x.arbitration_id == 0x080]
    timeout = 10 * RT_PERIOD_US * 1e-6
    for node, *_rest, t in emcy:
        assert timeout <= t - syncs[-1] <= timeout + RT_PERIOD_US * 1e-6, (node, t - syncs[-1])
    # Quick stop active, then (0.1 s later) switch on disabled; read by SDO (no SYNC, no TPDO).
    for n in NODES:
        assert state_of(master.sdo_read(n, 0x6041)) == "switch on disabled"


def departure(master: MiniMaster, forces: dict[int, int], cycles: int) -> np.ndarray:
    enable(master, forces)
    rows = []
    for _ in range(cycles):
        tp = master.cycle(0x0F, forces)
        rows.append([tp[n].position for n in NODES])
    return np.array(rows)


def simulated_counts(forces: dict[int, int], duration_s: float) -> tuple[np.ndarray, dict]:
    f = [forces[n] * RATED_N / 1000.0 for n in NODES]
    sim = model.simulate(model.params()["home"], [0.0] * 6, f, duration_s, 1e-4)
    steps = int(round(PERIOD_S / 1e-4))
    idx = np.arange(steps, len(sim["t"]), steps)
    L = np.column_stack([sim[f"L{n}"][idx] for n in NODES])
    return np.round((L - ZERO_M) / RES_M).astype(int), {k: v[idx] for k, v in sim.items()}


def test_departure_under_holding_forces_follows_the_model(master, processes, tmp_path):
    plant = start_plant(
        processes, rig_file(tmp_path, mode='"lockstep"', actuator_time_constant_s="0.0")
    )
    plant.boot(master)
    master.nmt(NMT_START)
    forces = holding_per_mille()
    got = departure(master, forces, 100)  # 0.2 s
    want, _ = simulated_counts(forces, 0.2)
    # The same RK4 on the same model and forces: the two lengths differ by rounding only, so
    # their encoder counts differ by at most the one count a value next to a .5 can go either way.
    assert np.abs(got - want).max() <= 1, np.abs(got - want).max()
    # Not a vacuous comparison: the unstable modes move the legs by many counts in 0.2 s.
    assert np.abs(got[-1] - home_counts()).max() > 100


def test_zero_force_falls_as_the_model_predicts(master, processes, tmp_path):
    plant = start_plant(
        processes, rig_file(tmp_path, mode='"lockstep"', actuator_time_constant_s="0.0")
    )
    plant.boot(master)
    master.nmt(NMT_START)
    zero = dict.fromkeys(NODES, 0)
    got = departure(master, zero, 50)  # 0.1 s: before any end stop or rest pad is reached
    want, sim = simulated_counts(zero, 0.1)
    for n in NODES:
        assert sim[f"L{n}"].min() > ZERO_M, "an end stop was reached: the model has none"
    assert sim["z"].min() > 0.2 + 0.1 + 0.02, "near the rest pads (|a_z| <= 0.1 m)"
    assert np.abs(got - want).max() <= 1
    assert (home_counts() - got[-1]).max() > 10_000, "it fell by more than 1 mm"


def tpdo_offsets(master: MiniMaster, monitor, cycles: int) -> np.ndarray:
    """Per SYNC and node n: arrival of TPDO1 n after the SYNC minus the bus time of n TPDOs,
    n x 115 us [us], from the kernel timestamps an independent socket saw (cycles x 6)."""
    for n in NODES:
        master.sdo_write(n, 0x1017, 0, 0, 2)  # no heartbeats between the TPDOs
    master.nmt(NMT_START)
    read_all(monitor, 0.3, max_s=30.0)
    t_start = time.time()  # kernel timestamps are CLOCK_REALTIME
    for _ in range(cycles):
        master.cycle(0x00)
    frames = [x for x in read_all(monitor, 0.3, max_s=30.0) if x.timestamp >= t_start]
    rows = []
    sync_t, tp, syncs, extra = None, {}, 0, []
    for x in frames:
        if x.arbitration_id == 0x080:
            sync_t, tp = x.timestamp, {}
            syncs += 1
        elif 0x181 <= x.arbitration_id <= 0x186 and sync_t is not None:
            node = x.arbitration_id - 0x180
            if node in tp:
                extra.append((syncs, node, x.data.hex()))
                continue
            tp[node] = x.timestamp
            if len(tp) == 6:
                rows.append([(tp[n] - sync_t) * 1e6 - n * TPDO1_US for n in NODES])
    assert syncs == cycles, f"{syncs} SYNCs seen for {cycles} sent"
    assert not extra, f"TPDOs twice after one SYNC (cycle, node, data): {extra[:10]}"
    assert len(rows) == cycles
    return np.array(rows)


TPDO1_US = 55 + 10 * 6  # TPDO1: 6 bytes, classic CAN at 1 Mbit/s (spec.md bus budget)


def late_bound_us(summary: dict, fewer_than: float) -> float:
    """The smallest lateness x [us] with fewer than `fewer_than` of the plant's frames later than
    x, from its histogram of 1 us buckets ([upper edge, frames]; the last bucket holds every
    frame from its lower edge on, so its bound is the largest lateness)."""
    hist = summary["bus_timing_late_histogram_us"]
    later = sum(n for _, n in hist)
    for edge_us, n in hist:
        later -= n
        if later < fewer_than:
            if edge_us >= 4096:  # BusTimingStats::kBuckets: the open-ended last bucket
                return summary["bus_timing_late_max_us"]
            return float(edge_us)
    raise AssertionError(f"the plant reported no lateness histogram: {summary}")


def test_bus_timing_tpdos_arrive_at_the_analytic_frame_times(master, monitor, processes, tmp_path):
    """A frame on a real bus cannot end before the frames ahead of it and itself were sent:
    TPDO n ends at the earliest n x 115 us after the SYNC. The plant's releases are never early,
    only late (a guest preempts it); so every arrival is at or after its analytic time (to the
    1 us of the timestamps), and the median spacing is off the analytic one by no more than a
    bound on the lateness the plant measured on its own clock. Without --bus-timing the
    never-early check fails."""
    cfg = rig_file(tmp_path, mode='"lockstep"')
    plant = start_plant(processes, cfg, "--bus-timing")
    plant.boot(master)
    try:
        off = tpdo_offsets(master, monitor, 200)
    except AssertionError as e:
        processes.stop_all()
        raise AssertionError(f"{e}; plant: {plant.stdout()}") from None
    processes.stop_all()
    summary = json.loads(plant.stdout())
    spacing = np.diff(off, axis=1).ravel() + TPDO1_US
    print(
        f"bus timing: TPDO n - SYNC - n x {TPDO1_US} us: median {np.median(off):.1f}, "
        f"min {off.min():.1f} us; spacing median {np.median(spacing):.1f} us; plant release "
        f"lateness mean {summary['bus_timing_late_mean_us']:.1f}, max "
        f"{summary['bus_timing_late_max_us']:.1f} us, p50 {summary['bus_timing_late_p50_us']:.0f}, "
        f"p71 {summary['bus_timing_late_p71_us']:.0f} us"
    )
    assert off.min() >= -1.0, "a TPDO arrived before a real bus could have delivered it"
    # Spacing = 115 us + e_n - e_n-1, e = kernel timestamp - release >= 0. The plant reads its
    # clock after each send returns and the kernel stamps a vcan frame inside that send, so
    # e <= the lateness l the plant counts, and |D| = |e_n - e_n-1| <= max(l_n, l_n-1).
    # |median D| <= median |D| <= median over the P pairs of max(l_n, l_n-1). No independence is
    # assumed: a frame is in at most two pairs, so fewer than half the pairs have a max above x
    # once fewer than P/4 frames (of all the plant sent, TPDOs or not) are later than x; x is then
    # a bound on the median. Plus 1 us for the timestamps' resolution.
    pairs = spacing.size
    bound_us = late_bound_us(summary, pairs / 4) + 1.0
    print(f"bound on |median spacing - {TPDO1_US} us|: {bound_us:.0f} us ({pairs} pairs)")
    assert abs(np.median(spacing) - TPDO1_US) <= bound_us
    # The control: without bus timing the check fails.
    processes.procs.clear()
    master.log.clear()
    start_plant(processes, cfg).boot(master)
    off0 = tpdo_offsets(master, monitor, 50)
    spacing0 = np.diff(off0, axis=1).ravel() + TPDO1_US
    print(
        f"without bus timing: spacing median {np.median(spacing0):.1f} us, "
        f"{100 * np.mean(off0 < -1.0):.0f} % of the TPDOs before their analytic times"
    )
    # The never-early bound is the one that must fail here (a burst of six frames puts the
    # last ones before their analytic times in a fifth of the cycles or more); the spacing's
    # median is printed above.
    assert off0.min() < -1.0


def test_plant_truth_on_lcm(master, processes, tmp_path, lcm_url):
    import lcm
    from stewart_hil.paths import import_lcm_types

    types = import_lcm_types()
    lc = lcm.LCM(lcm_url)
    got = []
    lc.subscribe("PLANT_TRUTH", lambda _ch, data: got.append(types.plant_truth_t.decode(data)))
    plant = start_plant(processes, rig_file(tmp_path, mode='"lockstep"'), "--lcm", lcm_url)
    plant.boot(master)
    master.nmt(NMT_START)
    tps = [master.cycle(0x00) for _ in range(5)]
    deadline = time.monotonic() + 5.0
    while len(got) < 5 and time.monotonic() < deadline:
        lc.handle_timeout(100)
    assert len(got) == 5
    assert [m.seq for m in got] == list(range(5))
    for m, tp in zip(got, tps, strict=True):
        counts = np.round((np.array(m.leg_length_m) - ZERO_M) / RES_M).astype(int)
        np.testing.assert_array_equal(counts, [tp[n].position for n in NODES])
        assert list(m.drive_state) == [1] * 6  # switch on disabled (cia402::State)
        assert m.kinetic_j == 0.0 and m.potential_j > 0.0


def test_canopen_package_as_an_independent_master(processes, tmp_path):
    import canopen

    net = canopen.Network()
    net.connect(interface="socketcan", channel=IFACE)
    try:
        nodes = [net.add_node(n, str(ROOT / "can_protocol" / "drive.eds")) for n in NODES]
        booted: set[int] = set()
        for n in NODES:
            net.subscribe(0x700 + n, lambda cob, data, _t: data[0] == 0 and booted.add(cob - 0x700))
        plant = start_plant(processes, rig_file(tmp_path, mode='"lockstep"'))
        deadline = time.monotonic() + 10.0
        while booted != set(NODES) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert booted == set(NODES), f"boot-ups: {sorted(booted)}; {plant.proc.stderr()}"
        home = home_counts()
        for node in nodes:
            assert node.sdo[0x1000].raw == 0x00020192
            node.sdo[0x6060].raw = 10
            assert node.sdo[0x6061].raw == 10
            node.sdo["Producer heartbeat time"].raw = 50
            canopen_map_rig_pdos(node, (0x6064, 0x6041))  # position first, then statusword
            node.nmt.state = "OPERATIONAL"
        for node in nodes:
            node.nmt.wait_for_heartbeat(2.0)
            assert node.nmt.state == "OPERATIONAL"
        counter = iter(range(1, 241))  # 0x1019 = 240: SYNC carries a counter

        def sync_and_collect() -> None:
            before = {node.id: node.tpdo[1].timestamp for node in nodes}
            net.sync.transmit(next(counter))
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                if all(node.tpdo[1].timestamp != before[node.id] for node in nodes):
                    return
                time.sleep(0.01)
            raise AssertionError(f"TPDO1 missing after SYNC: {before}")

        for _ in range(3):
            sync_and_collect()
        for node in nodes:
            assert node.tpdo[1]["Position actual value"].raw == home[node.id - 1]
            assert state_of(node.tpdo[1]["Statusword"].raw) == "switch on disabled"
        # CiA 402 shutdown through the RPDO the package built from the EDS.
        for node in nodes:
            node.rpdo[1]["Controlword"].raw = 0x06
            node.rpdo[1]["Target torque"].raw = 0
            node.rpdo[1].transmit()
        for _ in range(2):
            sync_and_collect()
        for node in nodes:
            assert state_of(node.tpdo[1]["Statusword"].raw) == "ready to switch on"
        nodes[0].nmt.state = "PRE-OPERATIONAL"
        assert nodes[0].sdo[0x1A00][1].raw == 0x60640020
    finally:
        net.disconnect()
