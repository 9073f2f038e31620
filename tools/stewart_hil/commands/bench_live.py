"""`stewart-hil bench-live`: the realtime rig's figures with and without the live Foxglove view."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add(
        "bench-live",
        help="the realtime rig's figures with and without --live (a viewer on the layout's "
        "topics, on every topic), the arms in turn",
    )
    p.add_argument(
        "--duration", type=float, default=10.0, help="seconds of trajectory time per run [s]"
    )
    p.add_argument("--repeat", type=int, default=3, help="how many times each arm runs")
    p.add_argument("--out", type=Path, help="output directory (default: results/bench-live/)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil bench-live`; the exit code."""
    from stewart_hil.experiments.live_bench import run_bench, table
    from stewart_hil.paths import RESULTS_DIR

    out = (args.out or RESULTS_DIR / "bench-live").resolve()
    result = run_bench(args.duration, args.repeat, out)
    print("\n".join(table(result)))
    bad = [r for r in result["rows"] if r["rc"] != 0 or r.get("viewer error")]
    for r in bad:
        print(f"stewart-hil bench-live: {r['arm']} run {r['run']}: {json.dumps(r)}")
    print(f"stewart-hil bench-live: every run's figures in {out / 'bench-live.json'}")
    return 1 if bad else 0
