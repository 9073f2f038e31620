"""One campaign run: a schedule given to `stewart-sil --faults` on the catalog's rig, with two
fault resets (one inside the schedule, one after every fault has cleared), and the invariants
checked on what it reports. A worker's task is `task(seed, run, k)`: it draws the schedule
itself and finds stewart-sil through STEWART_HIL_BIN or the installed prefix
(stewart_hil.paths.binary), so a Dask worker needs only the package and the binaries."""

from __future__ import annotations

import csv
import hashlib
import json
import subprocess
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from stewart_hil.errors import HilError
from stewart_hil.experiments.faults.bounds import CIRCLE_PERIOD_S, CIRCLE_RADIUS_M
from stewart_hil.experiments.faults.settings import RT, T_S
from stewart_hil.paths import CONFIG_DIR, binary, rig_key, rig_settings

from .oracle import CLEAR_CYCLES, MISSING, RPDO_TIMEOUT, Observed, check
from .schedule import Fault, draw_schedule, rules_toml, to_dict

# The catalog's realtime rig (50 Hz, the guest's slow-peer tolerances) with the drives' RPDO
# watchdog on, as case 8 has it: a lost command is then the drive's own fault.
CAMPAIGN_RIG = {**RT, "rpdo_timeout_periods": str(RPDO_TIMEOUT)}
# The cycle the law takes over in (stewart-sil's run_start_cycle: boot and enable take the same
# cycles in every run); a cycle's t_s is (cycle - RUN_START_CYCLE) periods.
RUN_START_CYCLE = 4
AFTER_RESET_S = 1.5  # the run goes on after the last reset: the enable sequence and a second


class CampaignRunError(HilError):
    """A run stewart-sil could not do (it refused its input or failed): which, and its message."""


@dataclass(frozen=True)
class Plan:
    """A run's resets and length, from its schedule alone."""

    reset_cycles: tuple[int, int]  # inside the schedule, after every fault has cleared
    duration_s: float

    def args(self) -> list[str]:
        out = ["--duration", repr(self.duration_s)]
        for c in self.reset_cycles:
            # the first cycle whose t_s reaches it: cycle c (a quarter period of slack)
            out += ["--fault-reset", repr((c - RUN_START_CYCLE - 0.25) * T_S)]
        return out

    @property
    def clear_cycle(self) -> int:
        return self.reset_cycles[1]


def plan(faults: list[Fault]) -> Plan:
    """The first reset in the middle of the widest window of a fault the master sees while it
    lasts (a TPDO1 missing, a bus-off), else of the widest window; the second CLEAR_CYCLES
    after the last window has ended."""
    seen = [f for f in faults if f.family in (*MISSING, "bus_off")] or faults
    if seen:
        w = max(seen, key=lambda f: (f.width, -f.from_sync))
        first = (w.from_sync + w.until_sync) // 2
        last = max(f.until_sync for f in faults) + CLEAR_CYCLES
    else:
        first, last = 80, 80 + CLEAR_CYCLES
    last = max(last, first + 1)
    return Plan((first, last), (last - RUN_START_CYCLE) * T_S + AFTER_RESET_S)


_SETS: list[str] | None = None


def rig_sets() -> list[str]:
    """CAMPAIGN_RIG as stewart-sil's --set arguments (dotted keys of config/rig.toml)."""
    global _SETS
    if _SETS is None:
        resolved = rig_settings()["resolved"]
        _SETS = [f"{rig_key(k, resolved)}={v}" for k, v in CAMPAIGN_RIG.items()]
    return _SETS


@dataclass
class Outcome:
    """A run's result: the invariants it violated and what the oracle saw."""

    faults: list[Fault]
    violations: list[str]
    obs: Observed
    digest: str  # sha256 of the CSV and of the JSON summary without its wall time
    checked: dict = field(default_factory=dict)  # what the oracle judged (oracle.check)

    def record(self, run: int) -> dict:
        """The small dict a worker returns."""
        s = self.obs.summary
        return {
            "run": run,
            "faults": [to_dict(f) for f in self.faults],
            "violations": self.violations,
            "reactions": [r["cause"] for r in s.get("reactions", [])],
            "applied": sum(int(r["applied"]) for r in s["faults"]["rules"]),
            "resets": [bool(r["accepted"]) for r in s.get("resets", [])],
            "digest": self.digest,
            "checked": self.checked,
            "sil_wall_s": float(s.get("wall_s", 0.0)),
        }


def run_schedule(
    faults: list[Fault], rules_file: Path | None = None, out: Path | None = None
) -> Outcome:
    """Runs a schedule in stewart-sil (its rules, or `rules_file` as given) and checks it.
    `out`: keep the rules, CSV and JSON there (else a temporary directory)."""
    with tempfile.TemporaryDirectory(prefix="stewart-campaign-") as tmp:
        d = out or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        if rules_file is None:
            rules_file = d / "rules.toml"
            rules_file.write_text(rules_toml(faults))
        p = plan(faults)
        cmd = [str(binary("stewart-sil")), "--config", str(CONFIG_DIR / "rig.toml")]
        for s in rig_sets():
            cmd += ["--set", s]
        cmd += ["--trajectory", "circle", "--circle-radius", repr(CIRCLE_RADIUS_M)]
        cmd += ["--circle-period", repr(CIRCLE_PERIOD_S), "--faults", str(rules_file)]
        cmd += [*p.args(), "--csv", str(d / "sil.csv")]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if r.returncode not in (0, 1) or not r.stdout.strip():
            raise CampaignRunError(
                f"stewart-sil exit {r.returncode} on {rules_file} "
                f"({', '.join(f.describe() for f in faults) or 'no faults'}): "
                f"{r.stderr.strip()[-400:] or 'no message'}"
            )
        summary = json.loads(r.stdout.strip().splitlines()[-1])
        raw = (d / "sil.csv").read_bytes()
        if out is not None:
            (d / "sil.json").write_text(r.stdout)
    states: dict[int, str] = {}
    l_ref: dict[int, list[float]] = {n: [] for n in range(1, 7)}
    for row in csv.DictReader(raw.decode().splitlines()):
        c = int(row["cycle"])
        states[c] = row["state"]
        for n in range(1, 7):
            ref = l_ref[n]
            ref.extend([float("nan")] * (c + 1 - len(ref)))
            ref[c] = float(row[f"L_ref{n}"])
    obs = Observed(summary, states, l_ref)
    counts: Counter = Counter()
    violations = check(faults, obs, p.clear_cycle, counts)
    return Outcome(faults, violations, obs, digest(raw, summary), dict(counts))


def digest(csv_bytes: bytes, summary: dict) -> str:
    """sha256 of a run's CSV and of its JSON summary without what is not the run's: the wall
    time, and each rule's line in its file (a replay file has its record above the rules)."""
    s = {k: v for k, v in summary.items() if k != "wall_s"}
    if "faults" in s:
        rules = [{k: v for k, v in r.items() if k != "line"} for r in s["faults"]["rules"]]
        s["faults"] = {**s["faults"], "rules": rules}
    h = hashlib.sha256(csv_bytes)
    h.update(json.dumps(s, sort_keys=True).encode())
    return "sha256:" + h.hexdigest()


def task(seed: int, run: int, k: int) -> dict:
    """A worker's task: run `run` of campaign `seed` with `k` faults; its record."""
    return run_schedule(draw_schedule(seed, run, k)).record(run)
