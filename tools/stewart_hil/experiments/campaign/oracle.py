"""The invariants a campaign checks in every run, from the schedule and what stewart-sil
reported (its JSON and its per-cycle CSV):

- explained: every reaction is one a fault of the schedule can cause, in that fault's window
  of cycles; none without one;
- detected: every fault the catalog says must be detected is, by its deadline, unless the rig
  had stopped running before it (it reacted to something else, or was re-enabling);
- bounded: the platform moves at most X from where each reaction began until a fault reset
  takes (stop_bound_um for the circle's speed);
- conserved: every frame an endpoint sent reached the other side, except those a rule
  dropped, and a rule's extra frames (duplicates, injections) arrived too;
- reset: a fault reset is refused while a fault the master sees is present, and once every
  fault has cleared it is accepted and the rig runs again.

The windows and deadlines are the catalog's: each is derived from the supervisor's tolerance
of that kind (config/rig.toml [supervisor]) as the catalog case of the family derives it."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from functools import cache

from stewart_hil.experiments.faults.bounds import (
    CIRCLE_RADIUS_M,
    CIRCLE_SPEED_M_S,
    open_loop_bound_um,
    stop_bound_um,
)
from stewart_hil.experiments.faults.settings import (
    _RIG,
    CONFLICT_CYCLES,
    HOME,
    IMPLAUSIBLE_CYCLES,
    LONGEST_TOLERANCE,
    N_MISSING,
    STALE_CYCLES,
    T_S,
)
from stewart_hil.model import open_loop_rate

from .schedule import Fault

RPDO_TIMEOUT = 3  # the campaign rig's drives: rpdo_timeout_periods (CAMPAIGN_RIG)
STALE_REF_M = float(_RIG["supervisor"]["stale_reference_motion_m"])
# X for every reaction: the circle's speed is the fastest the platform goes in a campaign run
# (after a fault reset it holds a pose).
X_UM, X_WHY = stop_bound_um(CIRCLE_SPEED_M_S)
# Every fault has cleared this many cycles after the last window's end: the longest tolerance
# of any kind, and a forged TPDO1's credit of misses (case 28's bound).
CLEAR_CYCLES = max(LONGEST_TOLERANCE, CONFLICT_CYCLES + N_MISSING + 1, RPDO_TIMEOUT + 1) + 2

MISSING = ("tpdo_drop", "tpdo_truncate", "tpdo_flags")  # the TPDO1 does not reach the law
TPDO_FAMILIES = (*MISSING, "tpdo_corrupt", "tpdo_hold", "tpdo_duplicate", "tpdo_delay",
                 "tpdo_reorder", "tpdo_drift")  # fmt: skip


@dataclass
class Effects:
    """What the schedule does to each cycle, rule by rule as the bridge applies them (the
    first rule in file order whose window is open acts on a frame)."""

    tpdo: dict[tuple[int, int], str] = field(default_factory=dict)  # (cycle, node): family
    rpdo_lost: set[tuple[int, int]] = field(default_factory=set)  # (cycle, node)
    # (cycle, node): a forged TPDO1 of that node arrives in that cycle (ten at 500 Hz), which
    # the controller takes for the node's own: the node is not missing there
    forged: set[tuple[int, int]] = field(default_factory=set)

    def missing(self, c: int, maybe: bool = False) -> bool:
        """Whether a TPDO1 is missing in cycle c; `maybe`: or may be. A held frame right after
        a missing one of its node may be: the intake takes a node's first TPDO1 after a miss for
        the late answer to the last SYNC where its position is closer to that SYNC's (a stale
        one is), and the cycle waits for another (TpdoIntake::expectAfterMiss). A forged TPDO1
        of the node stands in for its own, but after a miss it may be taken for that late
        answer: not missing, but it may be."""
        return any(self._missing(c, n, maybe) for n in range(1, 7))

    def _missing(self, c: int, n: int, maybe: bool) -> bool:
        if (c, n) in self.forged and not maybe:
            return False
        f = self.tpdo.get((c, n))
        if f in MISSING:
            return True
        return maybe and f == "tpdo_hold" and self._missing(c - 1, n, maybe)

    def runs(self, node: int, families: tuple[str, ...]) -> list[tuple[int, int]]:
        """Maximal runs [a, b) of cycles where `node`'s TPDO1 meets one of `families`."""
        cycles = sorted(c for (c, n), f in self.tpdo.items() if n == node and f in families)
        return _runs(cycles)


def _runs(cycles: list[int]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for c in cycles:
        if out and out[-1][1] == c:
            out[-1] = (out[-1][0], c + 1)
        else:
            out.append((c, c + 1))
    return out


def effects(faults: list[Fault]) -> Effects:
    e = Effects()
    for f in faults:
        for c in range(f.from_sync, f.until_sync):
            if f.family in TPDO_FAMILIES:
                e.tpdo.setdefault((c, f.node), f.family)  # the first rule acts
            elif f.family == "rpdo_drop":
                e.rpdo_lost.add((c, f.node))
            elif f.family == "forged_tpdo":
                e.forged.add((c, f.node))
    return e


@dataclass
class Window:
    """A reaction a fault may cause: its causes, and the cycles [lo, hi] it may latch in."""

    causes: tuple[str, ...]
    lo: int
    hi: int
    why: str


@dataclass
class Deadline:
    """A fault that must be detected: by cycle `by`, while the rig runs from `start` on."""

    start: int
    by: int
    why: str


def windows_and_deadlines(
    faults: list[Fault], e: Effects, l_ref: dict[int, list[float]] | None = None
) -> tuple[list[Window], list[Deadline]]:
    """The schedule's reaction windows and detection deadlines. `l_ref`: each node's reference
    length [m] per cycle (the CSV's), for a hold's deadline on the circle."""
    wins: list[Window] = []
    dls: list[Deadline] = []
    # Missing: the supervisor counts cycles with any TPDO1 missing in a row.
    for a, b in _runs(sorted({c for (c, _) in e.tpdo if e.missing(c, maybe=True)})):
        if b - a >= N_MISSING:
            why = f"TPDO1s missing (or held after a miss) in cycles [{a}, {b})"
            wins.append(Window(("missing TPDO",), a + N_MISSING - 1, b - 1, why))
    for a, b in _runs(sorted({c for (c, _) in e.tpdo if e.missing(c)})):
        if b - a >= N_MISSING:
            why = f"TPDO1s missing in cycles [{a}, {b}): missing_tpdo_cycles = {N_MISSING}"
            dls.append(Deadline(a, a + N_MISSING - 1, why))
    for n in range(1, 7):
        for a, b in e.runs(n, ("tpdo_corrupt",)):
            # implausible_position_cycles in a row, +1 where a cycle without a prediction lets
            # the law take the jump (case 14's band); a jump can also put a leg past its stroke
            # or the lengths beyond forward kinematics, in the first affected cycle
            why = f"node {n} position jumps in cycles [{a}, {b})"
            causes = ("implausible position", "stroke limit", "forward kinematics failed")
            wins.append(Window(causes, a, b + IMPLAUSIBLE_CYCLES, why))
            clean = not any(e.missing(c) for c in range(a - 1, a + IMPLAUSIBLE_CYCLES + 2))
            if b - a >= IMPLAUSIBLE_CYCLES and clean:
                dls.append(Deadline(a, a + IMPLAUSIBLE_CYCLES + 1, why))
        for a, b in e.runs(n, ("tpdo_hold",)):
            # A frozen count, stale once stale_position_cycles in a row should have moved it;
            # the stale replay can also be more than 1 mm from the prediction (case 9).
            why = f"node {n} TPDO1 held in cycles [{a}, {b})"
            wins.append(
                Window(("stale position", "implausible position"), a, b + IMPLAUSIBLE_CYCLES, why)
            )
            by = _stale_deadline(a, b, n, e, l_ref)
            if by is not None:
                dls.append(
                    Deadline(a, by, why + f": its reference moved > {STALE_REF_M:g} m a cycle")
                )
        lost = _runs(sorted(c for c, m in e.rpdo_lost if m == n))
        for a, b in lost:
            if b - a >= RPDO_TIMEOUT:
                # the drive's RPDO watchdog: EMCY 0x8250 at the RPDO_TIMEOUT-th SYNC without one
                why = f"node {n} RPDO1 lost in cycles [{a}, {b}): rpdo_timeout_periods = "
                why += str(RPDO_TIMEOUT)
                wins.append(Window(("EMCY",), a + RPDO_TIMEOUT, b - 1 + RPDO_TIMEOUT, why))
                dls.append(Deadline(a, a + RPDO_TIMEOUT, why))
    for f in faults:
        a, b = f.from_sync, f.until_sync
        if f.family == "foreign_sync":
            # seen in that cycle or the next (foreign_sync_cycles = 1); the drives see it too and
            # may send an EMCY first (case 27)
            why = f"foreign SYNCs in cycles [{a}, {b})"
            wins.append(Window(("foreign SYNC", "EMCY"), a, b + 1, why))
            dls.append(Deadline(a, a + 1, why))
        elif f.family == "forged_tpdo":
            why = f"forged TPDO1s of node {f.node} in cycles [{a}, {b})"
            hi = b + CONFLICT_CYCLES + N_MISSING
            wins.append(Window(("conflicting TPDO", "implausible position"), a, hi, why))
            if b - a > CONFLICT_CYCLES + N_MISSING:
                dls.append(Deadline(a, a + CONFLICT_CYCLES + N_MISSING, why))
    for a, b in bus_off_intervals(faults):
        # bus down in the cycle the bus-off arrives or the next (bus_down_cycles = 1, case 20);
        # a restart in the next cycle may come before the law sees it
        why = f"bus-off in cycle {a}, restarted in cycle {b}"
        wins.append(Window(("CAN bus down",), a, b + 1, why))
        if b - a >= 2:
            dls.append(Deadline(a, a + 1, why))
    return wins, dls


def bus_off_intervals(faults: list[Fault]) -> list[tuple[int, int]]:
    """The cycles [off, restarted) the controller's bus is off: each bus_off fault sends a
    bus-off at its window's first SYNC and a restart at its end, and the bridge sends the frames
    of one SYNC in file order; an interval runs from a bus-off to the next restart."""
    events = sorted(
        [(f.from_sync, k, 0, "off") for k, f in enumerate(faults) if f.family == "bus_off"]
        + [(f.until_sync, k, 1, "on") for k, f in enumerate(faults) if f.family == "bus_off"]
    )
    out: list[tuple[int, int]] = []
    start: int | None = None
    for sync, _, _, what in events:
        if what == "off" and start is None:
            start = sync
        elif what == "on" and start is not None:
            out.append((start, sync))
            start = None
    return out


def _stale_deadline(
    a: int, b: int, n: int, e: Effects, l_ref: dict[int, list[float]] | None
) -> int | None:
    """The cycle by which a hold of node n over [a, b) is stale: the supervisor's count of a
    frozen measurement rises in each cycle whose reference moved more than
    stale_reference_motion_m (doubt()'s frozen_under_reference), and a cycle without all
    TPDO1s pauses it; None where the reference does not move so long enough in the window."""
    if l_ref is None:
        return None
    ref = l_ref[n]
    count = 0
    for c in range(a, b):
        if e.missing(c) or e.missing(c - 1) or c < 1 or c >= len(ref):
            return None
        count = count + 1 if abs(ref[c] - ref[c - 1]) > STALE_REF_M else 0
        if count >= STALE_CYCLES:
            return c
    return None


def stop_bound(e: Effects, latched: int) -> tuple[float, str]:
    """X for a reaction latched in cycle `latched`: the circle's (X_UM), or, where the quick
    stop's RPDO1 to a drive is lost (dropped in the latching cycle and after), the catalog's
    open-loop bound for that drive holding its last force until its RPDO1 gets through or its own
    watchdog stops it, RPDO_TIMEOUT SYNCs on (cases 8 and 24), from the circle's speed and
    centripetal acceleration."""
    lost = 0
    for n in range(1, 7):
        k = 0
        while (latched + k, n) in e.rpdo_lost and k < RPDO_TIMEOUT:
            k += 1
        lost = max(lost, k)
    if lost == 0:
        return X_UM, X_WHY
    a0 = CIRCLE_SPEED_M_S**2 / CIRCLE_RADIUS_M
    x, why = open_loop_bound_um((lost + 2) * T_S, True, CIRCLE_SPEED_M_S, a0, _open_loop_rate())
    x, why = max((X_UM, X_WHY), (x, why))
    return x, f"the quick stop's RPDO1 lost {lost} cycle(s): {why}"


@cache
def _open_loop_rate() -> float:
    return open_loop_rate([float(v) for v in HOME.split(",")])


@dataclass
class Observed:
    """What one stewart-sil run showed: its JSON summary and, per cycle, its state and each
    node's reference length (the CSV's `state`, `L_ref1..6`)."""

    summary: dict
    states: dict[int, str]
    l_ref: dict[int, list[float]]


def check(
    faults: list[Fault], obs: Observed, clear_cycle: int, counts: Counter | None = None
) -> list[str]:
    """The violated invariants of one run, each as 'kind: what, where'. `counts` gets what was
    checked: reactions, detection deadlines (met, or not due: the rig had stopped running),
    resets judged."""
    counts = Counter() if counts is None else counts
    e = effects(faults)
    wins, dls = windows_and_deadlines(faults, e, obs.l_ref)
    s = obs.summary
    out: list[str] = []
    reactions = s.get("reactions", [])
    for r in reactions:
        cyc, cause = int(r["cycle"]), r["cause"]
        if not any(cause in w.causes and w.lo <= cyc <= w.hi for w in wins):
            near = [w.why for w in wins if cause in w.causes]
            out.append(
                f"unexplained: {cause!r} in cycle {cyc}"
                + (f" (windows of that cause: {'; '.join(near)})" if near else "")
            )
        move_um = float(r["move_m"]) * 1e6
        x_um, x_why = stop_bound(e, cyc)
        if move_um > x_um:
            out.append(
                f"excursion: {move_um:.0f} um after {cause!r} in cycle {cyc} > X = {x_um:.0f} um "
                f"({x_why})"
            )
    counts["reactions"] += len(reactions)
    for d in dls:
        cycles = range(d.start, d.by + 1)
        counts["deadlines"] += 1
        if all(obs.states.get(c) == "running" for c in cycles):
            out.append(f"undetected: {d.why}, running to cycle {d.by} without a reaction")
        elif obs.states.get(d.start) == "running" and any(
            obs.states.get(c) == "reacting" for c in cycles
        ):
            counts["detected"] += 1
    out += _frames(faults, s)
    out += _resets(faults, e, s, obs.states, clear_cycle, counts)
    return out


def _frames(faults: list[Fault], s: dict) -> list[str]:
    """Frame conservation, each way: what the bridge received from one side, less the frames
    its rules dropped, plus their duplicates and injections, is what it forwarded, what it still
    holds, and what it failed to send; and the other side received every frame forwarded."""
    links, rules = s["links"], s["faults"]["rules"]
    out: list[str] = []
    for q in ("controller", "bridge_controller_side", "plant", "bridge_plant_side"):
        if links[q]["queue_drops"]:
            out.append(f"lost: {links[q]['queue_drops']} frames to a full queue ({q})")
    if links["bridge_send_failures"]:
        out.append(f"lost: {links['bridge_send_failures']} frames the bridge failed to send")
    dirs = [d for f in faults for d in f.directions()]  # each rule's, in file order
    if len(dirs) != len(rules):
        return [f"rules: the bridge has {len(rules)}, the schedule made {len(dirs)}"]
    for way, sender, receiver in (
        ("to_plant", "controller", "plant"),
        ("to_controller", "plant", "controller"),
    ):
        delta = 0
        for d, rule in zip(dirs, rules, strict=True):
            if d != way:
                continue
            n = int(rule["applied"])
            if rule["action"] == "drop":
                delta -= n
            elif rule["action"] in ("duplicate", "inject"):
                delta += n
        got = int(links["bridge_received"][way])
        fwd, held = int(links["bridge_forwarded"][way]), int(links["bridge_pending"][way])
        if int(links[sender]["sent"]) != got:
            out.append(f"lost: {sender} sent {links[sender]['sent']}, the bridge received {got}")
        if fwd + held != got + delta:
            out.append(
                f"lost: {way}, the bridge received {got}, its rules add {delta:+d}, it forwarded "
                f"{fwd} and holds {held}"
            )
        if int(links[receiver]["received"]) != fwd:
            out.append(
                f"lost: {way}, the bridge forwarded {fwd}, the {receiver} received "
                f"{links[receiver]['received']}"
            )
    return out


def _resets(
    faults: list[Fault],
    e: Effects,
    s: dict,
    states: dict[int, str],
    clear_cycle: int,
    counts: Counter,
) -> list[str]:
    out: list[str] = []
    bus_off = bus_off_intervals(faults)
    for r in s.get("resets", []):
        c, ok = int(r["cycle"]), bool(r["accepted"])
        present = []
        if e.missing(c):
            present.append("a TPDO1 missing in that cycle")
        present += [f"bus-off since cycle {a}" for a, b in bus_off if a < c < b]
        # a jump in a count: the master cannot judge it at rest, but it has not cleared
        present += [
            f"node {n}'s count still jumped"
            for n in range(1, 7)
            if e.tpdo.get((c, n)) == "tpdo_corrupt"
        ]
        if present and states.get(c) == "reacting":
            counts["resets_while_present"] += 1
        if ok and present:
            out.append(f"reset: accepted in cycle {c} while {', '.join(present)}")
        if c >= clear_cycle and states.get(c) == "reacting":
            counts["resets_after_clearing"] += 1
        if c >= clear_cycle and states.get(c) == "reacting" and not ok:
            out.append(f"reset: refused in cycle {c}, every fault cleared: {r['message']}")
        if c >= clear_cycle and ok:
            after = [states[k] for k in sorted(states) if k > c]
            if "running" not in after:
                out.append(f"reset: accepted in cycle {c}, the rig did not run again")
    return out
