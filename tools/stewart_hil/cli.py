"""The `stewart-hil` command: a small argparse front end over the subcommands, one module each
in stewart_hil.commands (its parser, `register`, and its `run`)."""

from __future__ import annotations

import argparse
import subprocess
import sys

from stewart_hil.commands import (
    bench,
    bench_can2lcm,
    bench_live,
    budget,
    busload,
    campaign,
    demo,
    drives,
    export,
    faults,
    live,
    model,
    model_demo,
    paper,
    report,
    run,
    soak,
    sweep,
    test,
    timing,
    timing_stats,
    vcan,
    vm,
)
from stewart_hil.commands.common import adder
from stewart_hil.errors import HilError
from stewart_hil.provenance import version

# In the order `stewart-hil --help` lists them.
COMMANDS = (
    demo,
    model_demo,
    run,
    faults,
    soak,
    report,
    export,
    live,
    drives,
    test,
    vm,
    vcan,
    busload,
    budget,
    sweep,
    campaign,
    paper,
    bench,
    timing,
    timing_stats,
    bench_can2lcm,
    bench_live,
    model,
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stewart-hil",
        description="Stewart-Gough HIL rig: demo, tests and tools.",
        epilog="Examples: ./hil demo; ./hil test; ./hil test --quick; ./hil model ik --pose "
        "0 0 0.395 0 0 0",
    )
    p.add_argument("--version", action="version", version=f"stewart-hil {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add = adder(sub)
    for command in COMMANDS:
        command.register(add)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code. Every error of the package
    (HilError) is one line "stewart-hil: error: ..." and exit code 2."""
    from stewart_hil.paths import restore_stop_signals

    restore_stop_signals()
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except HilError as e:
        print(f"stewart-hil: error: {e}", file=sys.stderr)
        return 2
    except subprocess.TimeoutExpired as e:
        print(f"stewart-hil: error: {e.cmd[0]} timed out after {e.timeout} s", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
