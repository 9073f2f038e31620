"""A catalog case in the SIL: the same rig file, rules and scenario given to `stewart-sil
--faults`, whose fault bridge is stewart-faultbridge's rule engine in simulated time, and its
figures held against the guest run's: the same reaction, its latency within the case's band,
its excursion within the case's bound.

The SIL runs in lockstep, so the cases it takes are those that need neither a process signal
nor a command on the guest's bus (a link down, a full TX queue) nor a refused file."""

from __future__ import annotations

import csv
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

from stewart_hil.logs.report import FAULTS
from stewart_hil.paths import binary, write_rig_variant

from .bounds import CIRCLE_PERIOD_S, CIRCLE_RADIUS_M
from .case import Case, Result
from .measure import first_fault_cycle, reaction
from .settings import RT, T_S


def sil_takes(c: Case) -> bool:
    """Whether the SIL can run case `c`: a wire rule or a plant scenario, in lockstep."""
    return (
        c.clock == "lockstep"
        and c.signal is None
        and c.action is None
        and not c.refusals
        and bool(c.rules or c.scenario)
    )


@dataclass
class SilRun:
    """What `stewart-sil` measured for a case, in the guest run's terms (Result's)."""

    summary: dict  # stewart-sil's JSON
    cause: str = ""  # the latched fault ("" = no reaction), as Result.cause
    latched_cycle: int | None = None
    first_cycle: int | None = None  # the first affected cycle, as Result.first_cycle
    latency: int | None = None  # latched - first
    applied: int = 0  # the bridge's rule applications
    # the platform origin after the reaction [um]; None without one, or where a fault reset
    # lets the run go on after it
    excursion_um: float | None = None


def run_case_sil(c: Case, out: Path) -> SilRun:
    """Runs case `c` in `stewart-sil` (into `out`) with the guest run's rig file and rules."""
    out.mkdir(parents=True, exist_ok=True)
    cfg = write_rig_variant(out, {**RT, **c.rig})
    cmd = [str(binary("stewart-sil")), "--config", str(cfg), "--trajectory", c.trajectory]
    cmd += ["--duration", repr(c.duration_s), "--csv", str(out / "sil.csv")]
    if c.trajectory == "circle":
        cmd += ["--circle-radius", repr(CIRCLE_RADIUS_M), "--circle-period", repr(CIRCLE_PERIOD_S)]
    if c.rules:
        (out / "rules.toml").write_text("seed = 1\n" + c.rules)
        cmd += ["--faults", str(out / "rules.toml")]
    if c.scenario:
        (out / "scenario.toml").write_text(c.scenario)
        cmd += ["--scenario", str(out / "scenario.toml")]
    if c.expect.recover:
        # The guest run's resets: at 3/4 of the run, then twice more 5 cycles apart.
        for k in range(3):
            cmd += ["--fault-reset", repr(0.75 * c.duration_s + 5 * k * T_S)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    (out / "sil.log").write_text(p.stderr)
    if p.returncode != 0 or not p.stdout.strip():
        raise RuntimeError(f"stewart-sil exit {p.returncode}: {p.stderr.strip()[-400:]}")
    s = json.loads(p.stdout.strip().splitlines()[-1])
    with (out / "sil.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    run = SilRun(s)
    run.latched_cycle, run.cause = reaction(rows)
    rules = s.get("faults", {}).get("rules", [])
    run.applied = sum(int(x["applied"]) for x in rules)
    firsts = [int(x["first_sync"]) for x in rules if int(x["first_sync"]) >= 0]
    if firsts:
        run.first_cycle = min(firsts)
    elif c.scenario and c.expect.cause in FAULTS:
        run.first_cycle = first_fault_cycle(rows, c.expect.cause)
    if run.latched_cycle is not None and run.first_cycle is not None:
        run.latency = run.latched_cycle - run.first_cycle
    if run.latched_cycle is not None and not c.expect.recover:
        # stewart-sil's stop_move_m runs from the stop it asked for: at the reaction, but with
        # --fault-reset only at --duration, which is not the reaction's excursion.
        run.excursion_um = float(s["stop_move_m"]) * 1e6
    return run


def sil_problems(r: Result, sil: SilRun) -> list[str]:
    """Where the SIL's run of a case differs from the guest's beyond the case's own spread: the
    reaction (the guest's, or one of those the case allows), its latency (both in the case's
    band; a band of one cycle asks for equality), the excursion (both within the case's bound),
    and the rules' applications (both applied them)."""
    e = r.case.expect
    problems = []
    # A case that allows one of several reactions (Expect.cause "a|b": which comes first
    # depends on the cycle a frame lands in) asks the SIL for one of them, else for the guest's.
    allowed = e.cause.split("|") if "|" in e.cause else [r.cause]
    if sil.cause not in allowed:
        problems.append(
            f"reaction: SIL {sil.cause or 'none'!r}, guest {r.cause or 'none'!r}"
            + (f", the case allows {allowed}" if len(allowed) > 1 else "")
        )
    if e.latency is not None and r.latency is not None:
        lo, hi = e.latency
        if sil.latency is None or not lo <= sil.latency <= hi:
            problems.append(f"latency: SIL {sil.latency}, guest {r.latency}, band [{lo}, {hi}]")
    if r.bound_um is not None and sil.excursion_um is not None and sil.excursion_um > r.bound_um:
        problems.append(
            f"excursion: SIL {sil.excursion_um:.1f} um > bound {r.bound_um:.1f} um "
            f"(guest {r.excursion_um})"
        )
    if r.case.rules and (sil.applied == 0) != (r.applied == 0):
        problems.append(f"rule applications: SIL {sil.applied}, guest {r.applied}")
    return problems
