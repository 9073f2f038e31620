"""`stewart-hil bench-can2lcm`: throughput of the CAN->LCM bridge on vcan."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("bench-can2lcm", help="throughput of the CAN->LCM bridge on vcan")
    p.add_argument("--out", type=Path, help="output directory (default: results/bench-can2lcm/)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil bench-can2lcm`; the exit code."""
    from stewart_hil.experiments.can2lcm_bench import run_bench_can2lcm

    return run_bench_can2lcm(args.out)
