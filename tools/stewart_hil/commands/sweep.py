"""`stewart-hil sweep`: many SIL runs over a grid or random sample, in parallel."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder, add_workers


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("sweep", help="many SIL runs over a grid or random sample, in parallel")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="a grid axis: a rig-file key, payload_kg, inertia_scale, trajectory, "
        "outer_loop or duration_s (repeat for more axes)",
    )
    p.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="a sampled parameter (with --samples)",
    )
    p.add_argument("--samples", type=int, default=0, help="random runs over the --range's")
    p.add_argument("--seed", type=int, default=1, help="seed of the random sample")
    add_workers(p)
    p.add_argument("--out", help="output directory (default: results/sweep/<time>)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil sweep`; the exit code."""
    from stewart_hil.experiments.sweep import run_sweep

    return run_sweep(
        args.param,
        args.range,
        args.samples,
        args.seed,
        args.jobs,
        args.cluster,
        Path(args.out) if args.out else None,
    )
