"""`stewart-hil vcan`: create or remove a native vcan interface."""

from __future__ import annotations

import argparse

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("vcan", help="create or remove a native vcan interface")
    p.add_argument("action", choices=("up", "down"))
    p.add_argument("--can", default="vcan0", metavar="IFACE", help="the interface")
    p.add_argument("--fd", action="store_true", help="CAN FD MTU (72)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil vcan`; the exit code."""
    from stewart_hil.rig.vcan import vcan_down, vcan_up

    if args.action == "up":
        print(vcan_up(args.can, fd=args.fd))
    else:
        print(vcan_down(args.can))
    return 0
