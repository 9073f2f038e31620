"""`stewart-hil campaign`: seeded random fault schedules in the SIL, thousands of runs on local
processes or a Dask cluster, the invariants (oracle.py) checked in every run, and each violated
run written out shrunk and replayable (replay.py).

Run `i` of a campaign with seed `S` and `K` faults a run is the same schedule wherever it runs
(schedule.draw_schedule), and the SIL is deterministic, so a campaign gives the same table on
one core, on all of them, and on a cluster."""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from stewart_hil.errors import HilError
from stewart_hil.paths import RESULTS_DIR, binary, require
from stewart_hil.rig import progress

from . import replay as replay_file
from .schedule import FAMILIES, from_dict
from .sil_run import run_schedule, task


class CampaignError(HilError):
    """A campaign that cannot run as asked; says what and why."""


def _local(jobs: int, seed: int, runs: int, k: int, tick: Callable[[int], None]) -> list[dict]:
    out: list[dict] = []
    # Chunks keep the pool's overhead per run small (a run is some 40 ms of stewart-sil).
    chunk = max(1, min(32, runs // (8 * jobs)))
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for r in pool.map(task, [seed] * runs, range(runs), [k] * runs, chunksize=chunk):
            out.append(r)
            tick(len(out))
    return out


def _cluster(
    address: str, seed: int, runs: int, k: int, tick: Callable[[int], None]
) -> tuple[list[dict], int]:
    try:
        distributed = require("dask.distributed", "cluster")
    except ImportError as e:
        raise CampaignError(
            f"--cluster needs dask.distributed ({e}); pip install 'dask[distributed]'"
        ) from e
    try:
        client = distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError) as e:
        raise CampaignError(f"--cluster {address}: no Dask scheduler there ({e})") from e
    out: list[dict] = []
    with client:
        workers = len(client.scheduler_info().get("workers", {}))
        futures = client.map(task, [seed] * runs, range(runs), [k] * runs, pure=False)
        for fut in distributed.as_completed(futures):
            out.append(fut.result())
            tick(len(out))
    return sorted(out, key=lambda r: r["run"]), workers


def execute(
    seed: int, runs: int, k: int, jobs: int, cluster: str | None
) -> tuple[list[dict], int, float]:
    """Every run's record (in run order), the workers that ran them and the wall time [s]."""
    t0 = time.monotonic()

    def tick(done: int) -> None:
        rate = done / max(time.monotonic() - t0, 1e-9)
        eta = (runs - done) / rate if rate > 0 else math.inf
        progress.show(
            f"campaign: {done} of {runs} runs, {rate:.1f} runs/s, ETA {eta:.0f} s",
            final=done == runs,
        )

    if cluster:
        records, workers = _cluster(cluster, seed, runs, k, tick)
    else:
        binary("stewart-sil")  # refused here, before any worker starts, if it is missing
        records, workers = _local(jobs, seed, runs, k, tick), jobs
    return records, workers, time.monotonic() - t0


def table(records: list[dict]) -> dict:
    """The campaign's figures: runs, faults by family, reactions by cause, resets, violations by
    kind (the part of each message before its colon)."""
    families = Counter(f["family"] for r in records for f in r["faults"])
    reactions = Counter(c for r in records for c in r["reactions"])
    kinds = Counter(v.split(":", 1)[0] for r in records for v in r["violations"])
    checked: Counter = Counter()
    for r in records:
        checked.update(r.get("checked", {}))
    return {
        "runs": len(records),
        "faults": sum(families.values()),
        "faults_by_family": {f: families.get(f, 0) for f in FAMILIES},
        "rule_applications": sum(r["applied"] for r in records),
        "runs_with_a_reaction": sum(1 for r in records if r["reactions"]),
        "reactions_by_cause": dict(sorted(reactions.items())),
        "detections_due": checked["deadlines"],
        "detected_in_time": checked["detected"],
        "resets_accepted": sum(sum(r["resets"]) for r in records),
        "resets_while_a_fault_was_present": checked["resets_while_present"],
        "resets_after_every_fault_cleared": checked["resets_after_clearing"],
        "resets_refused": sum(len(r["resets"]) - sum(r["resets"]) for r in records),
        "violated_runs": sum(1 for r in records if r["violations"]),
        "violations_by_kind": dict(sorted(kinds.items())),
    }


def run_campaign(
    runs: int,
    seed: int,
    k: int,
    jobs: int | None,
    cluster: str | None,
    out: Path | None,
    shrink_max: int = 20,
) -> int:
    """The command: runs the campaign, writes runs.csv, summary.json and a replay file per
    violated run (the first `shrink_max` of them shrunk too); 0 without a violation, else 1."""
    if runs < 1 or k < 1:
        raise CampaignError(f"--runs {runs} --faults-per-run {k}: both must be >= 1")
    jobs = jobs or os.cpu_count() or 1
    out = out or RESULTS_DIR / "campaign" / time.strftime("%Y%m%d-%H%M%S")
    where = f"the Dask scheduler at {cluster}" if cluster else f"{jobs} local processes"
    print(f"stewart-hil campaign: {runs} SIL runs, seed {seed}, {k} faults a run, on {where}")
    records, workers, wall = execute(seed, runs, k, jobs, cluster)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "faults", "reactions", "resets_accepted", "violations", "digest"])
        for r in records:
            faults = "; ".join(from_dict(f).describe() for f in r["faults"])
            w.writerow([r["run"], faults, "; ".join(r["reactions"]), sum(r["resets"]),
                        " | ".join(r["violations"]), r["digest"]])  # fmt: skip
    t = table(records)
    t.update(
        seed=seed,
        faults_per_run=k,
        workers=workers,
        wall_s=round(wall, 2),
        runs_per_s=round(len(records) / wall, 2),
        runs_per_s_per_worker=round(len(records) / wall / max(workers, 1), 2),
    )
    bad = [r for r in records if r["violations"]]
    for n, r in enumerate(bad):
        faults = [from_dict(f) for f in r["faults"]]
        o = run_schedule(faults)
        path = out / "violations" / f"run-{r['run']:05d}.toml"
        replay_file.write(path, o, seed, r["run"], k, None)
        if n < shrink_max:
            small, tries = replay_file.shrink(o)
            shrunk = path.with_name(path.stem + "-shrunk.toml")
            replay_file.write(shrunk, small, seed, r["run"], k, len(faults))
            r["shrunk"] = {"faults": len(small.faults), "runs": tries}
    (out / "summary.json").write_text(json.dumps(t, indent=1) + "\n")
    print(
        f"{t['runs']} runs ({t['faults']} faults, {t['rule_applications']} rule applications) "
        f"in {wall:.1f} s on {workers} workers: {t['runs_per_s']} runs/s, "
        f"{t['runs_per_s_per_worker']} a worker"
    )
    print(f"reactions: {t['reactions_by_cause'] or 'none'}")
    print(f"violated runs: {t['violated_runs']} {t['violations_by_kind'] or ''}")
    for r in bad[:10]:
        print(f"  run {r['run']}: {r['violations'][0][:200]}")
        if "shrunk" in r:
            print(f"    shrunk to {r['shrunk']['faults']} fault(s) in {r['shrunk']['runs']} runs")
    written = f"{out / 'runs.csv'}, {out / 'summary.json'}"
    print("written: " + written + (f", {out / 'violations'}" if bad else ""))
    return 1 if bad else 0


def run_replay(path: Path, out: Path | None = None) -> int:
    """`--replay FILE [--out DIR]`: the run again (its CSV and JSON kept in `out`); 0 where it
    reproduced the recorded digest, else 1."""
    meta, o = replay_file.replay(path, out)
    same = o.digest == meta.get("digest")
    print(
        f"replay of run {meta.get('run')} (campaign seed {meta.get('seed')}), "
        f"{len(o.faults)} fault(s):"
    )
    for f in o.faults:
        print(f"  {f.describe()}")
    print(
        "reproduced bit for bit: " + o.digest
        if same
        else f"differs from the recorded run: {o.digest}, recorded {meta.get('digest')}"
    )
    print("violations: " + ("none" if not o.violations else ""))
    for v in o.violations:
        print(f"  {v}")
    if out is not None:
        print(f"written: {out / 'sil.csv'}, {out / 'sil.json'}")
    return 0 if same else 1
