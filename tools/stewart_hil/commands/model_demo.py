"""`stewart-hil model-demo`: the model alone: open loop and leg springs."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("model-demo", help="the model alone: open loop and leg springs")
    p.add_argument("--out", help="output directory (default: results/model-demo/<time>)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil model-demo`; the exit code."""
    from stewart_hil.experiments.demo import run_model_demo

    run_model_demo(Path(args.out) if args.out else None)
    return 0
