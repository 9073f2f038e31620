"""`stewart-hil bench`: build the release preset and run the benchmarks."""

from __future__ import annotations

import argparse

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("bench", help="build the release preset and run the benchmarks")
    p.add_argument("--repetitions", type=int, default=10)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil bench`; the exit code."""
    from stewart_hil.experiments.bench import run_bench

    return run_bench(args.repetitions)
