"""`stewart-hil report`: summary, plots and table of a rig run's LCM log."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("report", help="summary, plots and table of a rig run's LCM log")
    p.add_argument("log", type=Path)
    p.add_argument("--out", type=Path, help="output directory (default: the log's)")
    p.add_argument(
        "--animate",
        action="store_true",
        help="also render the platform (animation.mp4 with ffmpeg, else animation.gif)",
    )
    p.add_argument(
        "--seconds", type=float, help="with --animate: only the first S seconds of the run"
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil report`; the exit code."""
    from stewart_hil.logs.report import report, summary_text

    print(summary_text(report(args.log, args.out)))
    if args.animate:
        from stewart_hil.logs.animate import animate

        print(f"animation: {animate(args.log, args.out or args.log.parent, args.seconds)}")
    return 0
