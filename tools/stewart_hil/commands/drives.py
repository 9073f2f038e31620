"""`stewart-hil drives`: real drives: probe them (read only), check a vendor EDS."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder, adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("drives", help="real drives: probe them (read only), check a vendor EDS")
    dsub = p.add_subparsers(dest="drives_command", required=True, metavar="COMMAND")
    dadd = adder(dsub)
    prb = dadd(
        "probe",
        help="read each drive's identity, modes, scaling and NMT state by SDO (writes nothing)",
    )
    prb.add_argument("--can", required=True, metavar="IFACE", help="CAN interface (can0, vcan0)")
    prb.add_argument("--nodes", default="1-6", help="node IDs: 1-6, 1,3,5 (default 1-6)")
    prb.add_argument("--config", type=Path, help="rig file: the bitrate the interface must have")
    prb.add_argument("--json", action="store_true", help="one JSON object per node")
    prb.add_argument(
        "--rig-fragment",
        action="store_true",
        help="also the [drive]/[legs] keys the values give, and what must still be measured",
    )
    prb.add_argument(
        "--feed-unit-m",
        type=float,
        help="with --rig-fragment: the unit of the feed constant 0x6092 in metres (manual)",
    )
    prb.add_argument(
        "--timeout", type=float, default=0.5, help="SDO answer timeout per request [s]"
    )
    chk = dadd("check", help="a vendor EDS/DCF against every row of the master's SDO plan")
    chk.add_argument("--eds", type=Path, required=True, help="the drive's EDS or DCF")
    chk.add_argument("--config", type=Path, help="rig file (default: config/rig.toml)")
    chk.add_argument("--dcf", type=Path, metavar="DIR", help="write node<N>.dcf per node here")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil drives`; the exit code."""
    from stewart_hil.rig.drives import run_drives

    return run_drives(args)
