"""`stewart-hil timing-stats`: false alarms of the timing checks over repeated `timing` runs
(docs/timing.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add(
        "timing-stats",
        help="false alarms of the timing checks over repeated `timing` runs (docs/timing.md)",
    )
    p.add_argument("dirs", nargs="+", type=Path, help="output directories of stewart-hil timing")
    p.add_argument(
        "--k", type=float, help="the p99 ratio bound to evaluate (default: each point's profile's)"
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil timing-stats`; the exit code."""
    from stewart_hil.experiments.timing import false_alarm_report, load_points

    points = load_points(args.dirs)
    # Points with an injected regression (--inject) are reported per regression: for those the
    # failures are what the checks caught, not false alarms.
    arms: dict[str, list] = {}
    for p in points:
        arms.setdefault(p.inject, []).append(p)
    for inject, group in arms.items():
        if len(arms) > 1:
            print(f"== {inject or 'healthy (none injected)'}")
        print(false_alarm_report(group, args.k))
    return 0
