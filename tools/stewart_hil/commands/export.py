"""`stewart-hil export`: a rig log's decoded series as CSV, its frames as a candump log, or
all as MCAP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add(
        "export",
        help="a rig log's decoded series as CSV, its frames as a candump log, or all as MCAP",
    )
    p.add_argument("log", type=Path)
    p.add_argument(
        "--csv-dir", type=Path, metavar="DIR", help="write frames/cycles/telemetry CSV here"
    )
    p.add_argument("--candump", type=Path, metavar="FILE", help="write a can-utils log (canplayer)")
    p.add_argument(
        "--can", default="vcan0", metavar="IFACE", help="interface name in the candump log"
    )
    p.add_argument(
        "--mcap", type=Path, metavar="FILE", help="write every message as MCAP (Foxglove)"
    )
    p.add_argument(
        "--config",
        type=Path,
        help="--mcap: the rig file whose geometry the scene draws (default: config/rig.toml)",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil export`; the exit code."""
    from stewart_hil.logs.report import export

    if not args.csv_dir and not args.candump and not args.mcap:
        print(
            "stewart-hil export: error: give --csv-dir DIR, --candump FILE and/or --mcap FILE",
            file=sys.stderr,
        )
        return 2
    if args.csv_dir or args.candump:
        for line in export(args.log, args.csv_dir, args.candump, args.can):
            print(line)
    if args.mcap:
        from stewart_hil.logs.mcap_export import export_mcap

        n = export_mcap(args.log, args.mcap, args.config)
        per = ", ".join(f"{t} {k}" for t, k in n.messages.items())
        print(f"{args.mcap}: {sum(n.messages.values())} messages ({per})")
        for ch, k in n.skipped.items():
            print(f"{args.mcap}: skipped {k} events of {ch}")
    return 0
