"""A fault campaign's schedules: the fault families drawn from the catalog's cases (their
actions, targets and ranges), a run's schedule of K of them, the rules file it gives the
fault bridge, and what each fault does to each cycle (the oracle's ground truth).

Every family is one bridge rule on one COB-ID, acting on the bridge's SYNCs [from, until).
In the SIL the bridge's SYNC count is the controller's cycle number: a TPDO1 rule acts on the
answers to SYNCs from..until-1, an RPDO1 rule on the commands sent after them."""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field

from stewart_hil.experiments.faults.settings import (
    AT_SYNC,
    CAN_ERR_BUSOFF,
    CAN_ERR_RESTARTED,
    _rule,
)

TPDO1, RPDO1, SYNC_ID = 0x180, 0x200, 0x080
# The span the faults' windows start in [SYNCs]: from the catalog's AT_SYNC (the law has held
# the circle for 1.1 s) for 2 s at the catalog rig's 50 Hz.
SPAN_SYNCS = 100
# The widest window [SYNCs]: past each family's detection threshold (stale_position_cycles =
# 10 is the longest) so that both sides of every threshold are drawn.
MAX_WIDTH = 16
# A TPDO1 is the statusword (bytes 0-1) and 0x6064, the position in encoder counts (bytes 2-5).
TPDO1_LEN = 6
# Position jumps: bits 16-19 of 0x6064 (6.6 mm to 53 mm at 0.1 um a count), all beyond the
# supervisor's 1 mm one-cycle check, none beyond a leg's stroke from home.
JUMP_MASKS = (0x01, 0x02, 0x04, 0x08)
# A drift under every check: at most 25 um a cycle (a fortieth of the 1 mm check), and at most
# 0.5 mm in all, so the step back when its window ends is under the check too.
DRIFT_MAX_COUNTS, DRIFT_MAX_TOTAL_COUNTS = 250, 5000
# A forged TPDO1 of a third node (case 28's frame: 10.5 cm off) at 500 Hz, and a foreign SYNC
# at the rig's 50 Hz (case 27).
FORGED_TPDO1 = [0x37, 0x06, 0x00, 0x00, 0x10, 0x00]

# The families and their parameters' ranges. "missing": the frame does not reach the
# controller as a TPDO1 (dropped, truncated, remote or 29-bit: refused as malformed).
FAMILIES = (
    "tpdo_drop",  # case 2: missing
    "tpdo_truncate",  # case 12: missing (malformed)
    "tpdo_flags",  # case 13: missing (malformed)
    "tpdo_corrupt",  # case 14: a position jump
    "tpdo_hold",  # cases 9, 15: a stale position
    "tpdo_duplicate",  # case 10: no fault
    "tpdo_delay",  # case 11 in lockstep: waited for, no fault
    "tpdo_reorder",  # waited for, no fault
    "tpdo_drift",  # case 16: not detectable
    "rpdo_drop",  # case 8: the drive's RPDO watchdog, EMCY
    "foreign_sync",  # case 27
    "forged_tpdo",  # case 28
    "bus_off",  # case 20: bus-off, restarted when the window ends
)


@dataclass(frozen=True)
class Fault:
    """One fault of a schedule: its family, the node (1-6) it targets, its window of the
    bridge's SYNCs [from_sync, until_sync), and the family's parameters."""

    family: str
    node: int
    from_sync: int
    until_sync: int
    params: dict[str, object] = field(default_factory=dict, hash=False, compare=True)

    @property
    def width(self) -> int:
        return self.until_sync - self.from_sync

    def describe(self) -> str:
        extra = "".join(f" {k}={v}" for k, v in sorted(self.params.items()))
        return f"{self.family} node {self.node} SYNC [{self.from_sync}, {self.until_sync}){extra}"

    def directions(self) -> list[str]:
        """The direction of each rule rules() writes, in its order."""
        if self.family == "foreign_sync":
            return ["to_controller", "to_plant"]
        if self.family == "bus_off":
            return ["to_controller", "to_controller"]
        return ["to_plant" if self.family == "rpdo_drop" else "to_controller"]

    def rules(self, index: int) -> str:
        """Its bridge rules (TOML), named after its place `index` in the schedule."""
        name = f"{index}: {self.describe()}"
        w = {"from_sync": self.from_sync, "until_sync": self.until_sync}
        tpdo, p = TPDO1 + self.node, self.params
        f = self.family
        if f == "tpdo_drop":
            return _rule(name, "to_controller", "drop", cob_id=tpdo, **w)
        if f == "tpdo_truncate":
            return _rule(name, "to_controller", "truncate", cob_id=tpdo, dlc=p["dlc"], **w)
        if f == "tpdo_flags":
            return _rule(name, "to_controller", "flags", cob_id=tpdo, flags=p["flags"], **w)
        if f == "tpdo_corrupt":
            return _rule(
                name, "to_controller", "corrupt", cob_id=tpdo, bytes=[4], xor=[p["xor"]], **w
            )
        if f in ("tpdo_hold", "tpdo_duplicate"):
            return _rule(name, "to_controller", f.split("_")[1], cob_id=tpdo, **w)
        if f == "tpdo_delay":
            return _rule(name, "to_controller", "delay", cob_id=tpdo, delay_us=p["delay_us"], **w)
        if f == "tpdo_reorder":
            return _rule(name, "to_controller", "reorder", cob_id=tpdo, **w)
        if f == "tpdo_drift":
            return _rule(
                name, "to_controller", "drift", cob_id=tpdo, byte=2,
                counts_per_sync=p["counts_per_sync"], ramp_syncs=p["ramp_syncs"], **w,
            )  # fmt: skip
        if f == "rpdo_drop":
            return _rule(name, "to_plant", "drop", cob_id=RPDO1 + self.node, **w)
        if f == "foreign_sync":
            return "".join(
                _rule(f"{name} ({d})", d, "inject", id=SYNC_ID, data=[], rate_hz=50, **w)
                for d in ("to_controller", "to_plant")
            )
        if f == "forged_tpdo":
            return _rule(
                name, "to_controller", "inject", id=tpdo, data=FORGED_TPDO1, rate_hz=500, **w
            )
        if f == "bus_off":
            # bus-off at the window's first SYNC, restarted at its end: one frame each
            ends = ((CAN_ERR_BUSOFF, self.from_sync), (CAN_ERR_RESTARTED, self.until_sync))
            return "".join(
                _rule(
                    f"{name} ({'bus-off' if cls == CAN_ERR_BUSOFF else 'restarted'})",
                    "to_controller",
                    "inject",
                    error=True,
                    id=cls,
                    data=[],
                    rate_hz=1,
                    from_sync=at,
                    until_sync=at + 1,
                )  # fmt: skip
                for cls, at in ends
            )
        raise ValueError(f"fault family {f!r}: not one of {', '.join(FAMILIES)}")


def draw_fault(rng: random.Random) -> Fault:
    """One fault: a family, a node and a window uniformly, then the family's parameters."""
    family = rng.choice(FAMILIES)
    node = rng.randint(1, 6)
    start = AT_SYNC + rng.randrange(SPAN_SYNCS)
    width = rng.randint(1, MAX_WIDTH)
    params: dict[str, object] = {}
    if family == "tpdo_truncate":
        params["dlc"] = rng.randrange(TPDO1_LEN)
    elif family == "tpdo_flags":
        params["flags"] = rng.choice(("rtr", "extended"))
    elif family == "tpdo_corrupt":
        params["xor"] = rng.choice(JUMP_MASKS)
    elif family == "tpdo_delay":
        # under the period (20 ms) and over it; the lockstep rig waits up to 2 s
        params["delay_us"] = rng.randint(100, 30_000)
    elif family == "tpdo_drift":
        counts = rng.randint(1, DRIFT_MAX_COUNTS) * rng.choice((-1, 1))
        params["counts_per_sync"] = counts
        params["ramp_syncs"] = rng.randint(1, max(1, DRIFT_MAX_TOTAL_COUNTS // abs(counts)))
    return Fault(family, node, start, start + width, params)


def draw_schedule(seed: int, run: int, k: int) -> list[Fault]:
    """Run `run`'s schedule of `k` faults in a campaign of seed `seed`: the same for the same
    three numbers wherever it is drawn (its own random.Random, seeded from both)."""
    rng = random.Random(f"stewart-hil campaign {seed} {run}")
    return sorted((draw_fault(rng) for _ in range(k)), key=lambda f: (f.from_sync, f.family))


def rules_toml(faults: list[Fault], bridge_seed: int = 1) -> str:
    """The bridge's rules file for a schedule (file order is the schedule's: where two rules
    match a frame, the first acts)."""
    return f"seed = {bridge_seed}\n" + "".join("\n" + f.rules(i) for i, f in enumerate(faults))


def to_dict(f: Fault) -> dict:
    return asdict(f)


def from_dict(d: dict) -> Fault:
    """A Fault from to_dict's form, refusing an unknown family."""
    if d.get("family") not in FAMILIES:
        raise ValueError(f"fault family {d.get('family')!r}: not one of {', '.join(FAMILIES)}")
    return Fault(
        str(d["family"]), int(d["node"]), int(d["from_sync"]), int(d["until_sync"]),
        dict(d.get("params", {})),
    )  # fmt: skip
