"""`stewart-hil campaign`: seeded random fault schedules in the SIL, invariants in every run."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder, add_workers


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add(
        "campaign",
        help="seeded random fault schedules in the SIL, the invariants checked in every run",
    )
    p.add_argument("--runs", type=int, default=100, help="runs of the campaign (default 100)")
    p.add_argument("--seed", type=int, default=1, help="the campaign's seed (default 1)")
    p.add_argument(
        "--faults-per-run", type=int, default=3, metavar="K", help="faults a run (default 3)"
    )
    add_workers(p)
    p.add_argument(
        "--replay",
        metavar="FILE",
        help="run a violated run's file (violations/run-N.toml) again and compare its digest",
    )
    p.add_argument(
        "--shrink-max",
        type=int,
        default=20,
        metavar="N",
        help="shrink the first N violated runs (default 20)",
    )
    p.add_argument(
        "--out",
        help="output directory (default: results/campaign/<time>; with --replay: keep the run's "
        "CSV and JSON there, else nothing is kept)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil campaign`; the exit code."""
    from stewart_hil.experiments.campaign import run_campaign, run_replay

    if args.replay:
        return run_replay(Path(args.replay), Path(args.out) if args.out else None)
    return run_campaign(
        args.runs,
        args.seed,
        args.faults_per_run,
        args.jobs,
        args.cluster,
        Path(args.out) if args.out else None,
        args.shrink_max,
    )
