"""`stewart-hil vm`: run CMD in the QEMU test guest (vcan0 and LCM ready)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stewart_hil.commands.common import Adder
from stewart_hil.paths import RESULTS_DIR


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("vm", help="run CMD in the QEMU test guest (vcan0 and LCM ready)")
    p.add_argument("--kvm", choices=("auto", "on", "off"), default="auto")
    p.add_argument("--rwdir", action="append", default=[], help="writable dir (default results/)")
    p.add_argument("cmd", nargs=argparse.REMAINDER, help="-- CMD [ARGS...]")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil vm`; the exit code."""
    from stewart_hil.rig.vm import run_in_vm

    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if not cmd:
        print("stewart-hil vm: error: missing CMD (stewart-hil vm -- CMD)", file=sys.stderr)
        return 2
    rw = [Path(d).resolve() for d in args.rwdir] or [RESULTS_DIR]
    return run_in_vm(cmd, rwdirs=rw, kvm=args.kvm)
