"""`stewart-hil soak`: the rig for minutes at the guest's realtime rate, checked for lost frames
and for reactions that nothing on the machine explains.

The controller tracks the circle at 50 Hz in realtime (stewart_hil.rig.GUEST_RT), the plant on
the same bus, lcm-logger recording plant truth. The checks, from the processes' summaries, the
controller's CSV and the log:
- no frame lost: no kernel drop on either side, every frame the controller sent received;
- the tick allocated nothing, and the run ended in its safe stop;
- every reaction explained: in the cycles that led to it (its fault kind's tolerance, plus one)
  the guest stalled a process, seen independently of the supervisor: a gap between two of the
  plant's truth messages long enough to cover those cycles (_explaining_stall; the plant
  publishes one per SYNC), or a period the controller's clock skipped (an overrun). The TCG
  guest freezes for up to 0.64 s (docs/timing.md), far beyond any tolerance, so over minutes such
  reactions come; after each the soak presses the fault reset until the rig runs again (holding
  its pose from then on), and counts it. A reaction without such a stall fails the soak.
In realtime the drives' SYNC watchdog is on (SOAK_REALTIME): a freeze of the whole guest ends in
their quick stop 200 ms into it, instead of an open-loop flight as long as the freeze.
"""

from __future__ import annotations

import bisect
import csv
import json
import math
import os
import re
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from stewart_hil.experiments.faults import IFACE, LCM_URL
from stewart_hil.paths import RESULTS_DIR, binary, import_lcm_types, write_rig_variant
from stewart_hil.rig.guest import GUEST_LOCKSTEP, GUEST_RT
from stewart_hil.rig.processes import RigError, _settle, _stop, _wait_for, start_logger

T_S = 1.0 / float(GUEST_RT["rate_hz"])  # the cycle [s]
# A gap between two truth messages that shows a stall: the plant publishes once per SYNC, so a
# healthy gap is one period (plus the jitter of its wake-up, under half a period in the guest:
# p99 wake-up latency 0.3-4.8 ms at 20 ms, docs/timing.md).
STALL_GAP_S = 1.5 * T_S
# [supervisor] keys of the fault kinds, in the order of their bits (report.FAULTS)
KIND_KEYS = (
    "missing_tpdo",
    "implausible_position",
    "stale_position",
    "fk_failure",
    "heartbeat_lost",
    "emcy",
    "stroke_limit",
    "force_limit",
    "drive_nmt",
    "foreign_sync",
    "conflicting_tpdo",
    "drive_disabled",
    "bus_down",
    "tx_refused",
)


def settle_cycles(rig: dict) -> int:
    """Cycles the loop takes to settle after a disturbance (to 2 %: 4 / omega for its slowest
    pole): the outer loop's omega_r (PD; for the LQR of the double integrator K_P = sqrt(q1 / r)
    and omega_r = sqrt(K_P)) or the velocity observer's. A stall's late sample disturbs the loop
    this long, and a reaction to that disturbance (a force limit, then an implausible position a
    few cycles later: seen in the soak's first trial) follows within it."""
    c = rig["control"]
    if c["outer_loop"] == "pd":
        omega_r = float(c["pd"]["omega_r_rad_s"])
    else:
        omega_r = math.sqrt(math.sqrt(c["lqr"]["q"][0] / c["lqr"]["r"]))
    slowest = min(omega_r, float(c["observer_omega_rad_s"]))
    return math.ceil(4.0 / slowest / T_S)


def _explaining_stall(kind: int, rig: dict) -> tuple[int, float]:
    """For a reaction of fault kind `kind` (its bit number): how many cycles before the latch a
    stall that caused it can have begun, and how long it must have been [s]. A kind that reacts
    after n faulty cycles in a row: within n + 1 cycles and the loop's settling time before the
    latch, a stall of n - 1 periods at least (it covered the faulty cycles; the first and last
    may each be cut short), never less than STALL_GAP_S; a lost drive heartbeat needs the plant
    silent for the master's timeout."""
    sv = rig["supervisor"]
    n = int(sv[f"{KIND_KEYS[kind]}_cycles"]) if kind < len(KIND_KEYS) else 1
    back = n + 1 + settle_cycles(rig)
    if kind < len(KIND_KEYS) and KIND_KEYS[kind] == "heartbeat_lost":
        timeout_s = rig["controller"]["drive_heartbeat_timeout_ms"] / 1000.0
        return back + int(timeout_s / T_S), timeout_s
    return back, max(STALL_GAP_S, (n - 1) * T_S)


@dataclass
class Reaction:
    cycle: int
    cause: str
    stall: str = ""  # what explains it ("" = nothing)


@dataclass
class SoakResult:
    duration_s: float
    clock: str = "realtime"
    cycles: int = 0
    reactions: list[Reaction] = field(default_factory=list)
    resets: int = 0
    controller: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    stalls: int = 0  # truth gaps >= STALL_GAP_S in the whole run
    longest_gap_s: float = 0.0
    problems: list[str] = field(default_factory=list)
    stuck_at: str = ""  # the cycle the soak gave up at: every reset refused for STUCK_S

    @property
    def ok(self) -> bool:
        return not self.problems


# The enable sequence (after each fault reset) and the safe stop at the end within 10 s, not 1 s
# (the timing tests' values, stewart_hil.timing): the guest can starve the plant for seconds, and
# drives that take a re-enable's 0x06 1.33 s after it was sent outlast a 50-cycle enable
# timeout, which would end the soak. Waiting longer for drives that do answer is no fault; a
# drive that never does still ends the run, 10 s later.
#
# The drives' SYNC watchdog on, at 10 periods (200 ms): a freeze of the whole guest stops the
# controller's SYNCs, and the plant, catching up on its return, integrates the frozen time under
# the last forces; without the watchdog for all of it (440 ms of that throw the platform where
# its drives cannot hold it), with it only up to the watchdog, where the
# drives' quick stop begins (Plant::poll runs each timer at its own time). 200 ms is the open
# loop that the catalog's case 3 measures (a plant frozen for 0.2 s, then its quick stop: 0.35 mm
# off, docs/fault-catalog.md), and twice the 5-period stall the controller rides through without a
# reaction (case 25). Such a reaction is an EMCY (0x8100), explained like any by its truth gap.
SOAK_REALTIME = {
    "enable_timeout_s": "10.0",
    "stop_timeout_s": "10.0",
    "sync_timeout_periods": "10",
}

# Fault resets refused this long in a row end the soak: the rig cannot be brought back (the
# first hour-long run: a quick stop left leg 3 at 0.353 m, under its 0.36 m soft limit, on its
# brake, and every reset was refused for the stroke limit for the rest of the hour).
STUCK_S = 10.0


def _reset_while_reacting(ctl: subprocess.Popen, csv_path: Path, result: SoakResult) -> None:
    """The operator: while the controller's last CSV row says reacting, SIGUSR1 every 0.5 s
    (a reset is refused while a fault is present, and a stall may still be in the way); after
    STUCK_S of that, SIGINT: the safe stop ends the run, and the soak says why."""
    stuck = 0
    while ctl.poll() is None:
        time.sleep(0.5)
        try:
            with csv_path.open("rb") as fh:
                fh.seek(max(0, csv_path.stat().st_size - 4096))
                tail = fh.read().decode(errors="replace").splitlines()
        except FileNotFoundError:
            continue
        if len(tail) >= 2 and ",reacting," in tail[-2] and ctl.poll() is None:
            stuck += 1
            if stuck * 0.5 >= STUCK_S:
                result.stuck_at = tail[-2].split(",", 1)[0]
                ctl.send_signal(signal.SIGINT)
                return
            ctl.send_signal(signal.SIGUSR1)
            result.resets += 1
        else:
            stuck = 0


def _plant_late_ms(
    rows: list[dict], truths: list[tuple[float, float]], deadline_s: float
) -> list[float]:
    """For each row (a cycle of the controller's CSV): how long after its SYNC the plant answered
    it [ms], where that is after the TPDO deadline; [] where any was answered within it. The
    plant's answer to SYNC k: its first truth message whose last SYNC (`sync_utime`, the SYNC's
    arrival on the bus) is SYNC k or later; it publishes that right after the TPDOs it sent for
    it, so an answer after the deadline means the TPDOs were late on the bus, as a bus monitor
    would have seen them (`truths`: (utime, sync_utime) [s], both the guest's CLOCK_MONOTONIC,
    in order)."""
    answered = [a for _, a in truths]
    late = []
    for r in rows:
        sync_s = int(r["sync_ns"]) * 1e-9
        i = bisect.bisect_left(answered, sync_s)
        if i == len(truths) or truths[i][0] - sync_s <= deadline_s:
            return []
        late.append((truths[i][0] - sync_s) * 1e3)
    return late


def _tpdo_deadline_s(log: Path) -> float:
    """The controller's TPDO deadline after SYNC, from its start line [s]."""
    m = re.search(r"TPDO deadline (\d+) us after SYNC", log.read_text() if log.exists() else "")
    if not m:
        raise RigError(f"{log}: no 'TPDO deadline ... us after SYNC' line from the controller")
    return int(m[1]) * 1e-6


def _truth_times(log: Path) -> list[tuple[float, float]]:
    """Each plant truth message in order: when it was published and the arrival of the last SYNC
    it answered (CLOCK_MONOTONIC) [s]."""
    import lcm

    types = import_lcm_types()
    out = []
    ev_log = lcm.EventLog(str(log), "r")
    try:
        for ev in ev_log:
            if ev.channel == "PLANT_TRUTH":
                m = types.plant_truth_t.decode(ev.data)
                out.append((m.utime * 1e-6, m.sync_utime * 1e-6))
    finally:
        ev_log.close()
    return out


def run_soak(
    duration_s: float, out: Path, scenario: str = "", clock: str = "realtime"
) -> SoakResult:
    """The soak here (vcan0 must exist: the guest, or a native vcan). `scenario`: a plant
    scenario (TOML text), for the negative control: a fault with no stall must fail the soak."""
    if not Path(f"/sys/class/net/{IFACE}").exists():
        raise RigError(f"the soak needs {IFACE} (tools/vm/hil-env.sh)")
    out.mkdir(parents=True, exist_ok=True)
    res = SoakResult(duration_s, clock)
    # Lockstep: the guest's heartbeat times too (rig.GUEST_LOCKSTEP: a whole-guest freeze must
    # not read as a lost drive when the cycle itself waits for the plant).
    cfg = write_rig_variant(
        out, {**GUEST_RT, **(GUEST_LOCKSTEP if clock == "lockstep" else SOAK_REALTIME)}
    )
    url = os.environ.get("LCM_DEFAULT_URL", LCM_URL)
    log = out / "soak.lcmlog"
    procs: list[subprocess.Popen] = [start_logger(log, url)]
    try:
        plant_cmd = [str(binary("stewart-plant")), "--can", IFACE, "--config", str(cfg)]
        plant_cmd += ["--lcm", url, "--clock", clock]
        if scenario:
            (out / "scenario.toml").write_text(scenario)
            plant_cmd += ["--scenario", str(out / "scenario.toml")]
        with (out / "plant.json").open("w") as js, (out / "plant.log").open("w") as err:
            plant = subprocess.Popen(plant_cmd, stdout=js, stderr=err)
        procs.append(plant)
        _wait_for(out / "plant.log", "6 drives on", plant, "stewart-plant", 30.0)
        csv_path = out / "controller.csv"
        ctl_cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        ctl_cmd += ["--trajectory", "circle", "--duration", repr(float(duration_s))]
        ctl_cmd += ["--clock", clock, "--csv", str(csv_path)]
        ctl_cmd += ["--fault-record", str(out / "fault-record.csv")]
        with (out / "controller.json").open("w") as js, (out / "controller.log").open("w") as err:
            ctl = subprocess.Popen(ctl_cmd, stdout=js, stderr=err)
        procs.append(ctl)
        operator = threading.Thread(
            target=_reset_while_reacting, args=(ctl, csv_path, res), daemon=True
        )
        operator.start()
        try:
            ctl.wait(timeout=180 + 2 * duration_s)
        except subprocess.TimeoutExpired:
            res.problems.append("the controller did not finish")
        operator.join(timeout=2)
        _stop(plant)
        _settle(log, quiet_s=1.0)
    finally:
        for p in reversed(procs):
            _stop(p)
    _check(res, out)
    return res


def _last_json(path: Path) -> dict:
    text = path.read_text().strip() if path.exists() else ""
    return json.loads(text.splitlines()[-1]) if text else {}


def _check(res: SoakResult, out: Path) -> None:
    js = res.controller = _last_json(out / "controller.json")
    pj = res.plant = _last_json(out / "plant.json")
    if not js or not pj:
        res.problems.append(f"no summary from the {'controller' if not js else 'plant'}")
        return
    res.cycles = int(js["cycles"])
    if res.stuck_at:
        last = [x for x in (out / "controller.log").read_text().splitlines() if "refused" in x]
        res.problems.append(
            f"ended at cycle {res.stuck_at}: every fault reset refused for {STUCK_S:.0f} s "
            f"({last[-1].split(': ', 1)[-1] if last else 'no reason printed'})"
        )
    if js["state"] != "stopped":
        res.problems.append(f"the controller ended {js['state']}: {js.get('error')}")
    if js["allocations_in_tick"] != 0:
        res.problems.append(f"the tick allocated {js['allocations_in_tick']} times")
    drops = (js["kernel_drops"], pj["kernel_drops"])
    if any(drops):
        res.problems.append(f"kernel drops: controller {drops[0]}, plant {drops[1]}")
    # Every frame the controller sent reached the plant (the other way the plant goes on sending
    # heartbeats after the controller has ended: its kernel drops are the check there).
    if js["sent"] != pj["received"]:
        res.problems.append(f"controller sent {js['sent']}, plant received {pj['received']}")
    with (out / "controller.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if None not in r.values()]
    truths = _truth_times(out / "soak.lcmlog")
    times = [t for t, _ in truths]
    gaps = [(b - a, a, b) for a, b in zip(times, times[1:], strict=False) if b - a >= STALL_GAP_S]
    res.stalls = len(gaps)
    res.longest_gap_s = max((b - a for a, b in zip(times, times[1:], strict=False)), default=0.0)
    from stewart_hil.logs.report import FAULTS
    from stewart_hil.paths import rig_settings

    rig = rig_settings(out / "rig.toml")["resolved"]
    deadline_s = _tpdo_deadline_s(out / "controller.log")
    prev = "running"
    for k, r in enumerate(rows):
        if r["state"] == "reacting" and prev != "reacting":
            bits = int(r["cause"])
            kind = next((i for i in range(len(FAULTS)) if bits == 1 << i), len(FAULTS))
            rx = Reaction(int(r["cycle"]), FAULTS[kind] if kind < len(FAULTS) else hex(bits))
            cause = rx.cause
            back, need_s = _explaining_stall(kind, rig)
            lo = rows[max(0, k - back)]
            t0, t1 = int(lo["sync_ns"]) * 1e-9, int(r["sync_ns"]) * 1e-9
            stall = [g for g in gaps if g[2] >= t0 and g[1] <= t1 and g[0] >= need_s]
            if res.clock == "lockstep":
                # No wall clock in the loop: a guest stall only slows the run down (a TPDO
                # counts as missing after 1 s), so no reaction is explained by one.
                res.problems.append(f"reaction ({cause}) at cycle {rx.cycle} in lockstep")
            elif stall:
                rx.stall = f"plant truth gap of {max(g[0] for g in stall) * 1e3:.0f} ms"
            elif int(r["overruns"]) > int(lo["overruns"]):
                rx.stall = f"{int(r['overruns']) - int(lo['overruns'])} controller overruns"
            elif (
                kind < len(KIND_KEYS)
                and KIND_KEYS[kind] == "missing_tpdo"
                and (
                    late := _plant_late_ms(
                        rows[max(0, k - int(rig["supervisor"]["missing_tpdo_cycles"]) + 1) : k + 1],
                        truths,
                        deadline_s,
                    )
                )
            ):
                # The faulty cycles themselves: the plant answered each of their SYNCs after the
                # deadline (a slow plant, not one stall long enough for a truth gap).
                rx.stall = (
                    f"the plant answered {len(late)} SYNCs in a row after the "
                    f"{deadline_s * 1e3:.2f} ms deadline ({min(late):.1f}-{max(late):.1f} ms)"
                )
            else:
                res.problems.append(
                    f"reaction ({cause}) at cycle {rx.cycle} with no stall in cycles "
                    f"{lo['cycle']}..{r['cycle']}"
                )
            res.reactions.append(rx)
        prev = r["state"]


def summary_text(r: SoakResult) -> str:
    js, pj = r.controller, r.plant
    lines = [
        f"soak: {r.duration_s:.0f} s at {1 / T_S:.0f} Hz {r.clock}, {r.cycles} cycles, "
        f"{'ok' if r.ok else 'FAILED'}",
        f"frames: controller sent {js.get('sent')} / plant received {pj.get('received')}; "
        f"kernel drops controller {js.get('kernel_drops')} / plant {pj.get('kernel_drops')}",
        f"timing: late cycles {js.get('late_cycles')}, overruns {js.get('overruns')}, longest "
        f"late run {js.get('longest_late_run')}; plant lag max {pj.get('realtime_lag_max_s')} s, "
        f"truth gaps >= {STALL_GAP_S * 1e3:.0f} ms: {r.stalls} (longest "
        f"{r.longest_gap_s * 1e3:.0f} ms)",
        f"reactions: {len(r.reactions)}, fault resets sent {r.resets}"
        + "".join(
            f"\n  cycle {x.cycle}: {x.cause} ({x.stall or 'UNEXPLAINED'})" for x in r.reactions
        ),
    ]
    lines += [f"problem: {p}" for p in r.problems]
    return "\n".join(lines)


def main(duration_s: float, out: Path | None, clock: str = "realtime") -> int:
    """`stewart-hil soak`: here where vcan0 exists, else in the test guest. 0 if the soak met
    every check, 1 otherwise."""
    out = Path(out or RESULTS_DIR / "soak" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if Path(f"/sys/class/net/{IFACE}").exists():
        r = run_soak(duration_s, out, clock=clock)
        text = summary_text(r)
        (out / "summary.txt").write_text(text + "\n")
        print(text)
        print(f"log, CSV and summaries: {out}")
        return 0 if r.ok else 1
    import sys

    from stewart_hil.paths import bin_dir
    from stewart_hil.rig.vm import run_in_vm

    print("stewart-hil soak: no vcan0 here; running the soak in the test guest (TCG)")
    cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", sys.executable, "-m", "stewart_hil.cli"]
    cmd += ["soak", "--duration", repr(duration_s), "--out", str(out), "--clock", clock]
    # The guest's limit: the soak, its boot and its analysis of the log in the guest's Python
    # (TCG: about 40 times the host's 9 s for an hour's log): more than the default 3600 s for
    # an hour-long soak.
    return run_in_vm(
        cmd, rwdirs=[RESULTS_DIR.resolve(), out], timeout_s=max(3600.0, 1.5 * duration_s + 1800.0)
    )
