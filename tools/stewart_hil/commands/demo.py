"""`stewart-hil demo`: the rig's main job: the circle on the whole rig."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("demo", help="the rig's main job: the circle on the whole rig")
    p.add_argument("--out", help="output directory (default: results/demo/<time>)")
    p.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    p.add_argument(
        "--clock",
        choices=("auto", "realtime", "lockstep"),
        default="auto",
        help="auto: realtime with native vcan, lockstep in the TCG guest",
    )
    p.add_argument("--no-animate", action="store_true", help="skip the animation of the platform")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil demo`; the exit code."""
    from stewart_hil.experiments.demo import run_demo

    return run_demo(
        Path(args.out) if args.out else None,
        args.outer_loop,
        args.clock,
        animate=not args.no_animate,
    )
