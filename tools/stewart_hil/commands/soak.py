"""`stewart-hil soak`: the realtime rig for minutes: lost frames, unexplained reactions."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("soak", help="the realtime rig for minutes: lost frames, unexplained reactions")
    p.add_argument(
        "--duration", type=float, default=300.0, help="seconds of trajectory time (the circle) [s]"
    )
    p.add_argument("--out", type=Path, help="output directory (default: results/soak/<time>)")
    p.add_argument(
        "--clock",
        choices=["realtime", "lockstep"],
        default="realtime",
        help="realtime (default; reactions must be explained by a stall) or lockstep (none)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil soak`; the exit code."""
    from stewart_hil.experiments.soak import main as soak_main

    return soak_main(args.duration, args.out, args.clock)
