"""`stewart-hil model`: run stewart-model of the build under test."""

from __future__ import annotations

import argparse
import os

from stewart_hil.commands.common import Adder
from stewart_hil.paths import binary


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("model", help="run stewart-model of the build under test")
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil model`; the exit code."""
    cmd = [str(binary("stewart-model")), *args.args]
    os.execv(cmd[0], cmd)
    return 0
