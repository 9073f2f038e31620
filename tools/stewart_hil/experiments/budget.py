"""`stewart-hil budget`: the tracking error budget of the 10 mm circle, each line measured by
switching one effect off in the SIL (stewart-sil, exact model, rig-file variants), not estimated.

A line's share is sqrt(rms_nominal^2 - rms_without^2): what the rms loses in quadrature when that
effect alone is removed. The floor is the run with every switchable effect off. For independent
effects the squares add up to the nominal's square; the table says how close they come. The
quantisations make the rms depend on where each sample falls between counts: the scatter of the
nominal over SCATTER_RUNS circles whose radius differs by parts in 1e9 (tens of picometres, which
redraws that pattern and nothing else) is the resolution of every line.
docs/control.md "Error budget" holds the table this command printed.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

from stewart_hil.errors import HilError
from stewart_hil.paths import run_sil_variant

# Each effect and the rig-file keys that switch it off (values as TOML text).
EFFECTS: dict[str, dict[str, str]] = {
    # The plant's first-order force lag (0.5 ms) and the controller's model of it, together.
    "actuator lag (0.5 ms)": {"actuator_time_constant_s": "0.0", "force_time_constant_s": "0.0"},
    # 10 nm counts instead of 0.1 um: the quantisation's variance drops 100-fold. The quick stop
    # deceleration of 20 m/s^2 is then 2e9 counts/s^2, still within 0x6085's u32.
    "encoder quantisation (0.1 um)": {"encoder_resolution_m": "1.0e-8"},
    # A 50 N rated force with 30000 per-mille for the same 1500 N: a 0.05 N quantum for 0.5 N.
    "force quantisation (0.5 N)": {"rated_force_N": "50.0", "max_force_per_mille": "30000"},
    # FK to 1e-15 m instead of 1e-12 m (and, as a check of its size, 1e-9 m below).
    "FK tolerance (1e-12 m)": {"fk_tolerance_m": "1.0e-15"},
}
# What the controller does about them, switched off one at a time (the lines above then show
# the cost of not doing it).
NO_DOB = {"disturbance_observer_omega_rad_s": "0.0"}
MEASURES: dict[str, dict[str, str]] = {
    "lag not modelled by the controller": {"force_time_constant_s": "0.0"},
    "plain rounding instead of error feedback": {"force_quantiser": '"round"'},
    "FK to 1e-9 m": {"fk_tolerance_m": "1.0e-9"},
    # The disturbance observer takes up part of what the lag model does: both without it.
    "disturbance observer off": NO_DOB,
    "disturbance observer off, lag not modelled": {**NO_DOB, "force_time_constant_s": "0.0"},
}


@dataclass
class Line:
    name: str
    rms_m: float
    max_m: float

    def share_m(self, nominal_m: float) -> float:
        return math.sqrt(max(0.0, nominal_m**2 - self.rms_m**2))


class BudgetError(HilError):
    """A budget run that failed or reacted; says which variant and why."""


SCATTER_RUNS = 8
RADIUS_M = 0.01  # the circle's default radius


def sil(
    values: dict[str, str],
    outer_loop: str,
    rate_hz: float,
    duration_s: float = 4.0,
    radius_m: float = RADIUS_M,
) -> dict:
    """One stewart-sil circle on config/rig.toml with `values` replaced; its JSON summary."""
    args = ["--trajectory", "circle", "--outer-loop", outer_loop, "--rate", repr(rate_hz)]
    args += ["--duration", repr(duration_s), "--circle-radius", repr(radius_m)]
    with tempfile.TemporaryDirectory() as d:
        r = run_sil_variant(Path(d), values, args, timeout_s=300)
    if r.returncode != 0:
        raise BudgetError(f"stewart-sil with {values}: exit {r.returncode}: {r.stderr.strip()}")
    out = json.loads(r.stdout)
    if out["reaction"]:
        raise BudgetError(f"stewart-sil with {values}: the supervisor reacted ({out['cause']})")
    return out


def measure(outer_loop: str = "lqr", rate_hz: float = 500.0, radius_m: float = RADIUS_M) -> dict:
    """The nominal run, one run per effect off, the floor (all off) and one per measure off,
    on the circle of `radius_m` (the scatter's runs differ from it by parts in 1e9)."""
    nominal = sil({}, outer_loop, rate_hz, radius_m=radius_m)
    runs = [nominal["rms_error_m"]]
    for k in range(1, SCATTER_RUNS):
        runs.append(sil({}, outer_loop, rate_hz, radius_m=radius_m * (1 + k * 1e-9))["rms_error_m"])
    mean = sum(runs) / len(runs)
    scatter = math.sqrt(sum((r - mean) ** 2 for r in runs) / (len(runs) - 1))
    effects = []
    every: dict[str, str] = {}
    for name, values in EFFECTS.items():
        r = sil(values, outer_loop, rate_hz, radius_m=radius_m)
        effects.append(Line(name, r["rms_error_m"], r["max_error_m"]))
        every.update(values)
    floor = sil(every, outer_loop, rate_hz, radius_m=radius_m)
    measures = []
    for name, values in MEASURES.items():
        r = sil(values, outer_loop, rate_hz, radius_m=radius_m)
        measures.append(Line(name, r["rms_error_m"], r["max_error_m"]))
    n = nominal["rms_error_m"]
    shares = [e.share_m(n) for e in effects]
    total = math.sqrt(sum(s * s for s in shares) + floor["rms_error_m"] ** 2)
    return {
        "outer_loop": outer_loop,
        "rate_hz": rate_hz,
        "nominal": Line("nominal (everything on)", n, nominal["max_error_m"]),
        "effects": effects,
        "shares_m": shares,
        "floor": Line("floor (all of the above off)", floor["rms_error_m"], floor["max_error_m"]),
        "quadrature_sum_m": total,
        "scatter_m": scatter,
        "measures": measures,
    }


def table(b: dict) -> str:
    """The budget as a markdown table (um)."""
    n = b["nominal"].rms_m
    rows = [
        f"Circle 10 mm, {b['outer_loop'].upper()}, {b['rate_hz']:g} Hz, exact model, 4 s "
        "(`stewart-hil budget`):",
        "",
        "| effect switched off | rms without it [um] | max [um] | its share [um] |",
        "|---|---:|---:|---:|",
        f"| none (nominal) | {n * 1e6:.3f} | {b['nominal'].max_m * 1e6:.3f} | |",
    ]
    sigma = b["scatter_m"]
    for e, s in zip(b["effects"], b["shares_m"], strict=True):
        share = f"{s * 1e6:.3f}"
        if e.rms_m >= n:
            share = f"none resolved (rms {(e.rms_m - n) / sigma:+.1f} scatter)"
        rows.append(f"| {e.name} | {e.rms_m * 1e6:.3f} | {e.max_m * 1e6:.3f} | {share} |")
    f = b["floor"]
    rows.append(
        f"| all of them (floor) | {f.rms_m * 1e6:.3f} | {f.max_m * 1e6:.3f} | {f.rms_m * 1e6:.3f} |"
    )
    rows += [
        "",
        f"Shares and floor in quadrature: {b['quadrature_sum_m'] * 1e6:.3f} um against the "
        f"measured {n * 1e6:.3f} um ({(b['quadrature_sum_m'] / n - 1) * 100:+.1f} %). The "
        f"nominal's scatter over {SCATTER_RUNS} runs (radius changed by parts in 1e9): "
        f"{sigma * 1e6:.4f} um ({sigma / n * 100:.1f} %).",
        "",
        "| measure switched off | rms [um] | max [um] |",
        "|---|---:|---:|",
    ]
    for m in b["measures"]:
        rows.append(f"| {m.name} | {m.rms_m * 1e6:.3f} | {m.max_m * 1e6:.3f} |")
    return "\n".join(rows) + "\n"


def run_budget(outer_loop: str | None = None, rate_hz: float | None = None) -> int:
    """Measures and prints the budget (None: the rig file's outer loop and rate); returns 0."""
    from stewart_hil.paths import rig_settings

    control = rig_settings()["control"]
    outer_loop = outer_loop or control["outer_loop"]
    rate_hz = rate_hz or control["rate_hz"]
    print(table(measure(outer_loop, rate_hz)), end="")
    return 0
