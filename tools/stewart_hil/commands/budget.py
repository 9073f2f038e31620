"""`stewart-hil budget`: the circle's tracking error budget, effect by effect (SIL)."""

from __future__ import annotations

import argparse

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("budget", help="the circle's tracking error budget, effect by effect (SIL)")
    p.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    p.add_argument("--rate", type=float, help="control rate [Hz] (default: the rig file's)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil budget`; the exit code."""
    from stewart_hil.experiments.budget import run_budget

    return run_budget(args.outer_loop, args.rate)
