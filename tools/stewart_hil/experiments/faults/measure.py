"""What a case's run measured: from its CSV, the processes' summaries and its LCM log (plant
truth), the cycles of the fault and the reaction, the excursion, the drift, the losses."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from stewart_hil.logs.report import FAULTS
from stewart_hil.model import fk, open_loop_rate
from stewart_hil.paths import (
    import_lcm_types,
)

from .bounds import BRAKE_CLOSE_S, CLOSE_SUBSTEP_S, free_leg_band, open_loop_bound_um
from .case import Result
from .checks import _check
from .plot import _plot
from .settings import (
    AT_SYNC,
    BRAKE_HOLDING,
    DRIFT_SETTLE,
    DRIFT_SYNCS,
    DRIFT_WINDOW,
    HOME,
    OPERATION_ENABLED,
)


@dataclass
class Truth:
    """The plant's truth from a run's LCM log, one row per sample (once per SYNC answered)."""

    sync_ns: np.ndarray  # arrival of the SYNC each sample answers (guest CLOCK_MONOTONIC) [ns]
    t_s: np.ndarray  # simulated time [s]
    pose: np.ndarray  # (n, 6) [m, rad]
    twist: np.ndarray  # (n, 6) [m/s, rad/s]
    legs: np.ndarray  # (n, 6) [m]
    force: np.ndarray  # (n, 6) [N]
    drive: np.ndarray  # (n, 6) CiA 402 state
    brake: np.ndarray  # (n, 6) 0 open, 1 holding, 2 slipping
    injections: list


def _truth(log: Path) -> Truth:
    import lcm

    types = import_lcm_types()
    t, ts, pose, twist, legs, force, drive, brake, inj = [], [], [], [], [], [], [], [], []
    ev_log = lcm.EventLog(str(log), "r")
    try:
        for ev in ev_log:
            if ev.channel == "PLANT_TRUTH":
                m = types.plant_truth_t.decode(ev.data)
                # Each sample on the time of the SYNC it answers (its arrival on the bus, on
                # the controller's clock), not of its publication: a lockstep controller may
                # send the next SYNC before the plant has published the last one's truth.
                t.append(m.sync_utime * 1e3)
                ts.append(m.t_s)
                pose.append(m.pose_m_rad)
                twist.append(m.twist)
                legs.append(m.leg_length_m)
                force.append(m.force_applied_n)
                drive.append(list(m.drive_state))
                brake.append(list(m.brake_state))
            elif ev.channel == "FAULT_INJECTION":
                inj.append(types.fault_injection_t.decode(ev.data))
    finally:
        ev_log.close()
    p, w, le, f, d, b = (
        np.array(x, dtype=float).reshape(-1, 6) for x in (pose, twist, legs, force, drive, brake)
    )
    return Truth(np.array(t), np.array(ts), p, w, le, f, d, b, inj)


def _peaks(t_s: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The largest |v| and period-mean |dv/dt| of a series of vectors v (n, k) at times t_s."""
    dt = np.diff(t_s)
    dv = np.linalg.norm(np.diff(v, axis=0), axis=1)
    a = dv[dt > 1e-6] / dt[dt > 1e-6]
    return float(np.linalg.norm(v, axis=1).max()), float(a.max()) if len(a) else 0.0


def _window(tr: Truth, before: int, window_s: float) -> np.ndarray:
    return (tr.t_s >= tr.t_s[before] - window_s) & (np.arange(len(tr.t_s)) <= before)


def rest_motion(tr: Truth, before: int, window_s: float = 0.5) -> tuple[float, float]:
    """The origin's largest speed [m/s] and period-mean acceleration [m/s^2] in the `window_s`
    of truth up to sample `before` (inclusive): the law's motion at rest, open_loop_bound_um's
    v0 and a0."""
    w = _window(tr, before, window_s)
    return _peaks(tr.t_s[w], tr.twist[w, :3])


def leg_rest_motion(
    tr: Truth, before: int, node: int, window_s: float = 0.5
) -> tuple[float, float]:
    """Leg `node`'s largest speed [m/s] and period-mean acceleration [m/s^2] in the `window_s`
    of truth up to sample `before`, its speeds from its lengths between samples (plant truth
    has no leg speeds): free_leg_band's widening."""
    w = np.nonzero(_window(tr, before, window_s))[0]
    t, length = tr.t_s[w], tr.legs[w, node - 1]
    ok = np.diff(t) > 1e-6
    v = (np.diff(length)[ok] / np.diff(t)[ok]).reshape(-1, 1)
    return _peaks(t[1:][ok], v) if len(v) else (0.0, 0.0)


@cache
def _open_loop_rate() -> float:
    return open_loop_rate([float(x) for x in HOME.split(",")])


# How far a SYNC's arrival as the plant computes it may read early [ns]. The plant maps each
# frame's kernel stamp (REALTIME) onto MONOTONIC with an offset it reads once a second
# (stewart-plant's arrivalNs); a clock read in the TCG guest can wait for ms, and an offset read
# per frame put arrivals up to 2.63 ms before the controller's send. With the offset read once a
# second every arrival of the lockstep cases lies 72 µs or more after its send; the margin is for
# what a guest may still do. The next send comes at least 4.1 ms after a true arrival: the
# guest's lockstep pace sends a SYNC 10 ms after the last at the earliest
# (rig.GUEST_LOCKSTEP_MIN_PERIOD_MS) and the bridge delays one by 5.9 ms at most (case 2); in
# realtime it is a period less that delay. 4 ms lies between the two.
ARRIVAL_EARLY_NS = 4_000_000


def truth_cycles(truth_sync_ns: np.ndarray, sync_ns: np.ndarray, cyc: np.ndarray) -> np.ndarray:
    """The controller cycle whose SYNC each plant truth sample answered last (`truth_sync_ns`:
    that SYNC's arrival at the plant, from `_truth`): the last SYNC the controller sent
    (`sync_ns`, stamped before its send) by that arrival plus ARRIVAL_EARLY_NS.

    A SYNC reaches the plant after it was sent, and the next one is sent later still: in
    lockstep only once the TPDOs answering this one are in, in realtime a period later. A
    midpoint between two sends would not do: through the bridge a lockstep SYNC reached the plant
    5.9 ms after its send, past the middle to the next one, sent 11.2 ms after it (case 2).
    Nor would publication times: the plant may publish a truth after the next SYNC was sent,
    which moves the start of an excursion one period back (one more period of travel). Nor
    sample indices: a cycle the log has no sample of would shift every count after it.
    """
    if not len(sync_ns):
        return np.zeros(len(truth_sync_ns), dtype=int)
    k = np.searchsorted(sync_ns, truth_sync_ns + ARRIVAL_EARLY_NS, side="right") - 1
    return cyc[np.clip(k, 0, None)]


def reaction_start(
    truth_sync_ns: np.ndarray, sync_ns: np.ndarray, cyc: np.ndarray, latched_cycle: int
) -> int | None:
    """The plant truth sample a reaction's excursion is measured from: the last one answering a
    SYNC before the latching one (`truth_cycles`), or None where the controller logged no
    latching cycle."""
    if not (cyc == latched_cycle).any():
        return None
    before = np.nonzero(truth_cycles(truth_sync_ns, sync_ns, cyc) < latched_cycle)[0]
    return int(before[-1]) if len(before) else 0


def cycles_to_safe(
    tcycles: np.ndarray, held: np.ndarray, k0: int, latched_cycle: int
) -> int | None:
    """Cycles from the latching SYNC to the first truth sample from `k0` on that shows every
    drive held or disabled (`held`: per sample, all six), counted on the SYNCs the samples
    answer (`truth_cycles`); None where none does."""
    safe = np.nonzero(held & (np.arange(len(held)) >= k0))[0]
    return int(tcycles[safe[0]]) - latched_cycle if len(safe) else None


def missing_truth(tcycles: np.ndarray, cyc: np.ndarray) -> int:
    """Controller cycles within the span the plant truth answers that have no sample of their
    own: the plant publishes one per SYNC it reads, so any is a SYNC it never read (the bus
    down or stolen, the plant stopped) or a sample lost on the way to the log."""
    if not len(tcycles):
        return 0
    span = cyc[(cyc >= tcycles.min()) & (cyc <= tcycles.max())]
    return int(len(np.setdiff1d(span, tcycles)))


def _settled_shift(
    series: np.ndarray, cycles: np.ndarray, before: range, after: range
) -> tuple[np.ndarray, np.ndarray] | None:
    """The change of the means of `series` (n, k) over the samples whose cycle lies in `after`
    and in `before`, and its tolerance: the sum of the two windows' ranges (max - min). A settled
    law at rest keeps each value within its range around where it settled, so a window's mean
    lies within that range of it. None if a window has fewer than half its cycles."""
    b = np.isin(cycles, list(before))
    a = np.isin(cycles, list(after))
    if b.sum() < len(before) // 2 or a.sum() < len(after) // 2:
        return None

    def spread(w: np.ndarray) -> np.ndarray:
        return series[w].max(axis=0) - series[w].min(axis=0)

    return series[a].mean(axis=0) - series[b].mean(axis=0), spread(a) + spread(b)


def drift_effect(
    node: int,
    truth_legs: np.ndarray,
    truth_pose: np.ndarray,
    tcycles: np.ndarray,
    measured_legs: np.ndarray,
    cyc: np.ndarray,
    model_shift: np.ndarray,
) -> dict[str, float] | None:
    """Case 16's figures: how the drifting leg's true length (plant truth, per sample's cycle
    `tcycles`) and its measured length (the controller's L, per cycle `cyc`) changed from the
    DRIFT_WINDOW cycles before the drift to the DRIFT_WINDOW cycles from DRIFT_SETTLE after its
    ramp, the other legs' largest true change, and each one's tolerance (_settled_shift) [m];
    and the platform's true shift against `model_shift` (6: the pose the model's forward
    kinematics gives the reference lengths with the drift taken off this leg, less the pose
    without: drift_model_shift) [m, rad], by the component furthest off for its tolerance."""
    before = range(AT_SYNC - DRIFT_WINDOW, AT_SYNC)
    start = AT_SYNC + DRIFT_SYNCS + DRIFT_SETTLE
    after = range(start, start + DRIFT_WINDOW)
    truth = _settled_shift(truth_legs, tcycles, before, after)
    seen = _settled_shift(measured_legs, cyc, before, after)
    pose = _settled_shift(truth_pose, tcycles, before, after)
    if truth is None or seen is None or pose is None:
        return None
    i = node - 1
    others = [k for k in range(6) if k != i]
    worst = max(others, key=lambda k: abs(truth[0][k]) - truth[1][k])
    off = pose[0] - model_shift
    p = int(np.argmax(np.abs(off) - pose[1]))
    return {
        "truth_m": float(truth[0][i]),
        "truth_tol_m": float(truth[1][i]),
        "seen_m": float(seen[0][i]),
        "seen_tol_m": float(seen[1][i]),
        "others_m": float(truth[0][worst]),
        "others_tol_m": float(truth[1][worst]),
        "origin_m": float(np.linalg.norm(pose[0][:3])),
        "model_origin_m": float(np.linalg.norm(model_shift[:3])),
        "pose_component": p,
        "pose_off": float(off[p]),
        "pose_tol": float(pose[1][p]),
    }


def drift_model_shift(reference_lengths: np.ndarray, node: int, drift_m: float) -> np.ndarray:
    """Where the model puts the platform when the law holds the measured lengths at
    `reference_lengths` [m] and leg `node` measures `drift_m` too long: the forward kinematics
    of the true lengths less that of the reference [m, rad] (6)."""
    true = np.array(reference_lengths, dtype=float)
    true[node - 1] -= drift_m
    a, b = fk(true.tolist()), fk(list(reference_lengths))
    if not (a["converged"] and b["converged"]):
        raise RuntimeError(f"stewart-model fk did not converge for {true} or {reference_lengths}")
    return np.asarray(a["pose"]) - np.asarray(b["pose"])


def reaction(rows: list[dict]) -> tuple[int | None, str]:
    """The first reacting row of a controller CSV: its cycle and its cause's name (the CSV's,
    as a fault reset clears the summary's latch); (None, "") without a reaction."""
    latched = [x for x in rows if x["state"] == "reacting"]
    if not latched:
        return None, ""
    bits = int(latched[0]["cause"])
    name = next((FAULTS[k] for k in range(len(FAULTS)) if bits == 1 << k), f"0x{bits:x}")
    return int(latched[0]["cycle"]), name


def first_fault_cycle(rows: list[dict], cause: str) -> int | None:
    """The first cycle that shows fault `cause` (a plant scenario's first affected cycle)."""
    bit = 1 << FAULTS.index(cause)
    faulty = [int(x["cycle"]) for x in rows if int(x["faults"]) & bit]
    return faulty[0] if faulty else None


def _measure(
    r: Result, out: Path, sig_ns: int | None, plot: bool, acted_ns: int | None = None
) -> None:
    c, e = r.case, r.case.expect
    with (out / "controller.csv").open() as fh:
        # A SIGKILLed controller may leave its last row cut short.
        rows = [x for x in csv.DictReader(fh) if None not in x.values() and x["overruns"]]
    cyc = np.array([int(x["cycle"]) for x in rows])
    sync_ns = np.array([int(x["sync_ns"]) for x in rows])
    states = [x["state"] for x in rows]
    tr = _truth(out / "case.lcmlog")
    t_ns, pose, legs, force = tr.sync_ns, tr.pose, tr.legs, tr.force
    drive, brake, inj = tr.drive, tr.brake, tr.injections
    np.savez(out / "truth.npz", sync_ns=t_ns, pose=pose, legs=legs, force=force)
    if inj:
        r.first_cycle = int(min(m.sync for m in inj))
        r.last_cycle = int(max(m.sync for m in inj))
    elif sig_ns is not None and c.signal:
        # A stopped plant: the first SYNC after the signal gets no TPDOs. A stopped controller:
        # the cycle in progress at the signal is the first that ends late.
        after = cyc[sync_ns > sig_ns]
        before = cyc[sync_ns <= sig_ns]
        if c.signal[0] == "controller":
            r.first_cycle = int(before[-1]) if len(before) else None
        else:
            r.first_cycle = int(after[0]) if len(after) else None
        resumed = cyc[sync_ns > sig_ns + int(c.signal[3] * 1e9)]
        r.last_cycle = int(resumed[0]) if len(resumed) else None
    elif sig_ns is not None and acted_ns is not None and c.action:
        # The command acts somewhere between its start and its return: the cycle in progress
        # at its start is the first it may affect; SYNCs sent while it ran widen the bound.
        before = cyc[sync_ns <= sig_ns]
        r.first_cycle = int(before[-1]) if len(before) else None
        r.action_slack = int(((sync_ns > sig_ns) & (sync_ns <= acted_ns)).sum())
        undone = cyc[sync_ns > acted_ns + int(c.action[2] * 1e9)]
        r.last_cycle = int(undone[0]) if len(undone) else None
    elif c.scenario and c.expect.cause in FAULTS:
        # The first cycle that shows the expected fault (a late TPDO earlier is not it).
        r.first_cycle = first_fault_cycle(rows, c.expect.cause)
    r.applied = sum(int(x.get("applied", 0)) for x in r.bridge.get("rules", []))
    js = r.controller
    r.latched_cycle, r.cause = reaction(rows)
    if r.latched_cycle is not None and r.first_cycle is not None:
        r.latency = r.latched_cycle - r.first_cycle
    r.kernel_drops = sum(int(x.get("kernel_drops", 0)) for x in (js, r.plant, r.bridge))
    r.brake_slips = int(r.plant.get("brake_slips", 0))
    tcycles = truth_cycles(t_ns, sync_ns, cyc)
    r.truth_missing = missing_truth(tcycles, cyc)
    if r.latched_cycle is not None and len(t_ns):
        k0 = reaction_start(t_ns, sync_ns, cyc, r.latched_cycle)
        if k0 is not None:
            held = (drive != OPERATION_ENABLED) & (
                (brake == BRAKE_HOLDING) | (drive < OPERATION_ENABLED)
            )
            safe = cycles_to_safe(tcycles, held.all(axis=1), k0, r.latched_cycle)
            r.safe_cycles = None if safe is None else float(safe)
            d = pose[k0:] - pose[k0]
            r.excursion_um = float(np.linalg.norm(d[:, :3], axis=1).max() * 1e6)
            r.excursion_mrad = float(np.abs(d[:, 3:]).max() * 1e3)
    if e.drives_react and r.excursion_um is None and "stop_excursion_max_m" in r.plant:
        # No SYNC, no plant truth on LCM: the plant's own figure (from where the first drive's
        # stop began, the largest leg excursion while stopping) stands in.
        r.excursion_um = float(r.plant["stop_excursion_max_m"]) * 1e6
    r.bound_um, r.bound_why = e.excursion_um, e.excursion_why
    if e.open_loop_s is not None and r.first_cycle is not None and len(t_ns):
        kf = reaction_start(t_ns, sync_ns, cyc, r.first_cycle)
        if kf is not None:
            v0, a0 = rest_motion(tr, kf)
            r.bound_um, r.bound_why = open_loop_bound_um(
                e.open_loop_s, e.open_loop_counted, v0, a0, _open_loop_rate()
            )
    if e.free_leg is not None and r.first_cycle is not None and len(t_ns):
        kf = reaction_start(t_ns, sync_ns, cyc, r.first_cycle)
        if kf is not None:
            v0, a0 = leg_rest_motion(tr, kf, e.free_leg)
            lo, hi = free_leg_band(e.free_leg)
            widen = v0 + a0 * BRAKE_CLOSE_S
            r.free_leg_band = (lo - widen, hi + widen)
            r.free_leg_why = (
                f"leg {e.free_leg} free for {BRAKE_CLOSE_S * 1e3:.0f} to "
                f"{(BRAKE_CLOSE_S + CLOSE_SUBSTEP_S) * 1e3:.0f} ms from rest at home: "
                f"{lo:.4f}..{hi:.4f} m/s (stewart-model simulate), +- {widen * 1e3:.2f} mm/s "
                f"of the leg's motion at rest ({v0 * 1e3:.2f} mm/s, {a0 * 1e3:.1f} mm/s^2)"
            )
        if "brake_close_speed_max_m_per_s" in r.plant:
            r.free_leg_speed = float(r.plant["brake_close_speed_max_m_per_s"])
    if e.drift is not None:
        measured = np.array([[float(x[f"L{i}"]) for i in range(1, 7)] for x in rows])
        ref = [x for x in rows if int(x["cycle"]) == AT_SYNC - 1]
        if ref:
            ref_l = np.array([float(ref[0][f"L_ref{i}"]) for i in range(1, 7)])
            shift = drift_model_shift(ref_l, *e.drift)
            r.drift = drift_effect(e.drift[0], legs, pose, tcycles, measured, cyc, shift)
    if e.recover and "reacting" in states:
        # Back to running after the reaction: the reset was taken and the drives re-enabled.
        r.recovered = "running" in states[states.index("reacting") :]
    _check(r)
    if not plot:
        return
    try:
        _plot(r, out, t_ns, legs, force, sync_ns, cyc)
    except Exception as ex:  # a plot must not hide the measurement
        r.problems.append(f"plot failed: {ex}")
