"""`stewart-hil paper`: regenerate the seed paper's experiments (SIL)."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("paper", help="regenerate the seed paper's experiments (SIL)")
    p.add_argument("--out", help="output directory (default: results/paper)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil paper`; the exit code."""
    from stewart_hil.experiments.paper import run_paper

    run_paper(Path(args.out) if args.out else None)
    return 0
