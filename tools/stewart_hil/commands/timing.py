"""`stewart-hil timing`: the rig's timing next to cyclictest, per rate (docs/timing.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("timing", help="the rig's timing next to cyclictest, per rate (docs/timing.md)")
    p.add_argument("--rates", default="100,250,500,1000", help="SYNC rates [Hz], comma separated")
    p.add_argument("--load", action="store_true", help="each rate also under stress-ng CPU load")
    p.add_argument("--fd", action="store_true", help="CAN FD bus (1 / 5 Mbit/s)")
    p.add_argument(
        "--duration", type=float, default=10.0, help="seconds of trajectory time per point [s]"
    )
    p.add_argument("--out", type=Path, help="output directory (default: results/timing/<time>)")
    p.add_argument("--repeat", type=int, default=1, help="measure each point this many times")
    p.add_argument(
        "--stall-every",
        type=int,
        default=0,
        help="negative control: stewart-stall takes the controller's CPU 1.5 periods every N",
    )
    p.add_argument(
        "--baseline",
        choices=("traffic", "idle"),
        default="traffic",
        help="cyclictest's environment: the rig's traffic from a lower-priority controller "
        "(default), or no master on the bus (for comparison)",
    )
    p.add_argument(
        "--inject",
        default="none",
        help="test-only regressions preloaded into the measured controller, comma separated, "
        "one point each per repetition: none (healthy), sched-other, sleep, compute, mutex "
        "(tests/timing/regress_shim.cpp; docs/timing.md)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil timing`; the exit code."""
    from stewart_hil.experiments.timing_run import run_timing

    try:
        rates = [float(r) for r in args.rates.split(",") if r.strip()]
    except ValueError:
        print(
            f"stewart-hil timing: error: --rates {args.rates!r}: give rates in Hz",
            file=sys.stderr,
        )
        return 2
    if not rates or min(rates) <= 0:
        print(
            "stewart-hil timing: error: --rates needs at least one rate > 0",
            file=sys.stderr,
        )
        return 2
    from stewart_hil.experiments.timing import INJECTIONS

    injects = [i.strip() for i in args.inject.split(",") if i.strip()]
    unknown = [i for i in injects if i != "none" and i not in INJECTIONS]
    if not injects or unknown:
        print(
            f"stewart-hil timing: error: --inject {args.inject!r}: give none or one of "
            f"{', '.join(INJECTIONS)}, comma separated",
            file=sys.stderr,
        )
        return 2
    return run_timing(
        rates,
        args.load,
        args.fd,
        args.duration,
        args.out,
        args.repeat,
        args.stall_every,
        args.baseline,
        ["" if i == "none" else i for i in injects],
    )
