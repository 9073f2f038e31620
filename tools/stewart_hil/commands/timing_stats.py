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
    p.add_argument("--k", type=float, help="the p99 ratio bound to evaluate (default K_P99)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil timing-stats`; the exit code."""
    from stewart_hil.experiments.timing import K_P99, false_alarm_report, load_points

    print(false_alarm_report(load_points(args.dirs), args.k or K_P99))
    return 0
