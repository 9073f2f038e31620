"""`stewart-hil faults`: the fault catalog: each case injected, measured, one table and plots."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("faults", help="the fault catalog: each case injected, measured, one table and plots")
    p.add_argument("--cases", help="comma-separated case numbers (default: all)")
    p.add_argument("--out", type=Path, help="output directory (default: results/faults/<time>)")
    p.add_argument(
        "--write-docs", action="store_true", help="replace docs/fault-catalog.md's catalog table"
    )
    p.add_argument(
        "--repeat", type=int, default=1, help="run each case this many times (false alarms)"
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil faults`; the exit code."""
    from stewart_hil.experiments.faults import main as faults_main

    if args.repeat < 1 or (args.repeat > 1 and args.write_docs):
        print("stewart-hil faults: error: --repeat must be >= 1, and 1 with --write-docs")
        return 2
    return faults_main(args.cases, args.out, args.write_docs, args.repeat)
