"""`stewart-hil sweep`: many stewart-sil runs over a grid or a random sample of parameters, on
all cores or on a Dask distributed cluster (`--cluster ADDRESS`), with one CSV row and one JSON
summary per run and a plot of the rms error against each swept parameter.

A parameter is a rig-file key of config/rig.toml (`rate_hz`, `omega_r_rad_s`,
`disturbance_observer_omega_rad_s`, ...), or one of the plant's model errors: `payload_kg` (mass
added to the true platform, the nominal model unchanged) and `inertia_scale` (every inertia of
the true model times this), or `trajectory` / `outer_loop` / `duration_s` of the run. Every run is
deterministic (lockstep SIL), so a row depends only on its parameters: the same sweep gives the
same rows locally and on a cluster.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import random
import re
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from stewart_hil.errors import HilError
from stewart_hil.paths import (
    CONFIG_DIR,
    RESULTS_DIR,
    binary,
    require,
    rig_leaf_paths,
    rig_settings,
    run_sil_variant,
)
from stewart_hil.rig import progress

RUN_KEYS = {"trajectory": "circle", "outer_loop": "lqr", "duration_s": "4.0"}
MODEL_KEYS = ("payload_kg", "inertia_scale")
RESULT_COLUMNS = (
    "state",
    "reaction",
    "cause",
    "rms_error_m",
    "max_error_m",
    "peak_force_N",
    "saturated_cycles",
    "cycles",
)


class SweepError(HilError):
    """A sweep that cannot run as asked; says which parameter or run and why."""


def parse_grid(specs: list[str]) -> dict[str, list[str]]:
    """NAME=V1,V2,... into {NAME: [V1, V2, ...]} (values as text)."""
    grid: dict[str, list[str]] = {}
    for s in specs:
        name, sep, values = s.partition("=")
        if not sep or not name or not values:
            raise SweepError(f"--param {s!r}: expected NAME=V1,V2,...")
        grid[name.strip()] = [v.strip() for v in values.split(",") if v.strip()]
    return grid


def parse_ranges(specs: list[str]) -> dict[str, tuple[float, float]]:
    """NAME=LO:HI into {NAME: (LO, HI)}."""
    out: dict[str, tuple[float, float]] = {}
    for s in specs:
        name, sep, rng = s.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            sep2 = ""
        if not sep or not sep2:
            raise SweepError(f"--range {s!r}: expected NAME=LO:HI with numbers")
    return out


def grid_runs(grid: dict[str, list[str]]) -> list[dict[str, str]]:
    """Every combination of the grid's values, in a fixed order."""
    names = list(grid)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]


def random_runs(ranges: dict[str, tuple[float, float]], n: int, seed: int) -> list[dict[str, str]]:
    """n uniform samples of the ranges, reproducible from the seed."""
    rng = random.Random(seed)
    return [{k: repr(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()} for _ in range(n)]


def _rig_keys() -> set[str]:
    """Every key name of the rig file as the loader reads it (paths.rig_settings)."""
    return {p.rsplit(".", 1)[-1] for p in rig_leaf_paths(rig_settings()["resolved"])}


def check_params(names: list[str]) -> None:
    """Refuses a parameter that is none of the known kinds, naming the kinds."""
    known = _rig_keys() | set(MODEL_KEYS) | set(RUN_KEYS)
    for n in names:
        if n not in known:
            raise SweepError(
                f"parameter {n!r}: not a key of config/rig.toml, nor one of "
                f"{', '.join(MODEL_KEYS + tuple(RUN_KEYS))}"
            )


def write_true_model(out: Path, payload_kg: float, inertia_scale: float) -> None:
    """config/paper.toml with the platform mass + payload_kg and every inertia scaled."""
    text = (CONFIG_DIR / "paper.toml").read_text()

    def scaled(m: re.Match) -> str:  # the numbers of the matrix, not the key's "m2"
        num = r"-?\d+\.?\d*(?:e-?\d+)?"
        return m[1] + re.sub(num, lambda x: repr(float(x[0]) * inertia_scale), m[2])

    text = re.sub(
        r"(?m)^mass_kg = ([0-9.]+)", lambda m: f"mass_kg = {float(m[1]) + payload_kg}", text
    )
    text = re.sub(r"(?s)(\ninertia_kg_m2 = )(\[.*?\n\])", scaled, text, count=1)
    text = re.sub(
        r"(?m)^(lower|upper)_inertia_kg_m2 = ([0-9.e-]+)",
        lambda m: f"{m[1]}_inertia_kg_m2 = {float(m[2]) * inertia_scale!r}",
        text,
    )
    (out / "true.toml").write_text(text)


def run_one(params: dict[str, str], sil_path: str) -> dict:
    """One stewart-sil run for `params` (a worker's task: everything it needs is passed in);
    its CSV row (parameters and results) and the run's full JSON summary."""
    run = {**RUN_KEYS, **{k: v for k, v in params.items() if k in RUN_KEYS}}
    rig = {k: v for k, v in params.items() if k not in RUN_KEYS and k not in MODEL_KEYS}
    with tempfile.TemporaryDirectory() as d:
        if any(k in params for k in MODEL_KEYS):
            write_true_model(
                Path(d),
                float(params.get("payload_kg", 0.0)),
                float(params.get("inertia_scale", 1.0)),
            )
            rig["true"] = '"true.toml"'
        args = ["--trajectory", run["trajectory"], "--outer-loop", run["outer_loop"]]
        args += ["--duration", run["duration_s"]]
        r = run_sil_variant(Path(d), rig, args, sil=sil_path)
    if r.returncode not in (0, 1):
        return {"row": {**params, "state": "refused", "cause": r.stderr.strip()}, "summary": {}}
    summary = json.loads(r.stdout)
    row = {**params, **{k: summary[k] for k in RESULT_COLUMNS}}
    return {"row": row, "summary": summary}


def execute(runs: list[dict[str, str]], jobs: int, cluster: str | None) -> list[dict]:
    """Runs every parameter set, locally on `jobs` processes or on the Dask scheduler at
    `cluster`; the results in the order of `runs`."""
    sil_path = str(binary("stewart-sil"))
    results: list[dict | None] = [None] * len(runs)
    t0 = time.monotonic()

    def tick(done: int) -> None:
        rate = done / max(time.monotonic() - t0, 1e-9)
        eta = (len(runs) - done) / rate if rate > 0 else math.inf
        progress.show(
            f"sweep: {done} of {len(runs)} runs, {rate:.1f} runs/s, ETA {eta:.0f} s",
            final=done == len(runs),
        )

    if cluster:
        try:
            distributed = require("dask.distributed", "cluster")
            Client, dask_completed = distributed.Client, distributed.as_completed
        except ImportError as e:
            raise SweepError(
                f"--cluster needs dask.distributed ({e}); pip install 'dask[distributed]'"
            ) from e
        try:
            client = Client(cluster, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise SweepError(f"--cluster {cluster}: no Dask scheduler there ({e})") from e
        with client:
            futures = {
                client.submit(run_one, p, sil_path, pure=False): i for i, p in enumerate(runs)
            }
            for n, fut in enumerate(dask_completed(futures), 1):
                results[futures[fut]] = fut.result()
                tick(n)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(run_one, p, sil_path): i for i, p in enumerate(runs)}
            for n, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                tick(n)
    return [r for r in results if r is not None]


def write(out: Path, results: list[dict], names: list[str]) -> Path:
    """runs.csv, one JSON summary per run and rms.png; returns the CSV's path."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    path = out / "runs.csv"
    columns = [*names, *RESULT_COLUMNS]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for i, r in enumerate(results):
            w.writerow(r["row"])
            (out / "runs" / f"{i:04d}.json").write_text(
                json.dumps({"params": {k: r["row"][k] for k in names}, **r["summary"]}) + "\n"
            )
    _plot(out / "rms.png", results, names)
    return path


def _plot(path: Path, results: list[dict], names: list[str]) -> None:
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = []
    for n in names:
        try:
            [float(r["row"][n]) for r in results]
            numeric.append(n)
        except ValueError:
            pass
    fig, axes = plt.subplots(
        1, max(1, len(numeric)), figsize=(4.5 * max(1, len(numeric)), 3.6), squeeze=False
    )
    for ax, n in zip(axes[0], numeric, strict=False):
        ok = [r["row"] for r in results if r["row"].get("state") == "stopped"]
        ax.semilogy([float(r[n]) for r in ok], [r["rms_error_m"] * 1e6 for r in ok], "o")
        ax.set_xlabel(n)
        ax.set_ylabel("rms leg error [um]")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"stewart-hil sweep: {len(results)} SIL runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sweep(
    params: list[str],
    ranges: list[str],
    samples: int,
    seed: int,
    jobs: int | None,
    cluster: str | None,
    out: Path | None,
) -> int:
    """The command: builds the run list, runs it, writes and summarises; returns 0, or 1 when
    a run ended in a reaction or failed."""
    grid = parse_grid(params)
    rngs = parse_ranges(ranges)
    if grid and rngs:
        raise SweepError("give either --param (a grid) or --range with --samples, not both")
    if rngs and samples < 1:
        raise SweepError("--range needs --samples N (N >= 1)")
    runs = grid_runs(grid) if grid else random_runs(rngs, samples, seed)
    names = list(grid or rngs)
    if not runs:
        raise SweepError("nothing to sweep: give --param NAME=V1,V2 or --range NAME=LO:HI")
    check_params(names)
    out = out or RESULTS_DIR / "sweep" / time.strftime("%Y%m%d-%H%M%S")
    jobs = jobs or os.cpu_count() or 1
    where = f"the Dask scheduler at {cluster}" if cluster else f"{jobs} local processes"
    print(f"stewart-hil sweep: {len(runs)} SIL runs of {', '.join(names)} on {where}")
    t0 = time.monotonic()
    results = execute(runs, jobs, cluster)
    path = write(out, results, names)
    bad = [
        r["row"] for r in results if r["row"].get("state") != "stopped" or r["row"].get("reaction")
    ]
    print(
        f"{len(results)} runs in {time.monotonic() - t0:.1f} s: {path}, {out / 'rms.png'}; "
        f"{len(bad)} with a reaction or failure"
    )
    return 1 if bad else 0
