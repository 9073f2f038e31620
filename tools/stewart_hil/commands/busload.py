"""`stewart-hil busload`: worst-case bus load of the rig's cycle."""

from __future__ import annotations

import argparse

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("busload", help="worst-case bus load of the rig's cycle")
    # The flags and defaults of stewart-busload, which this prints in words.
    p.add_argument("--drive-count", type=int, default=6, help="number of drives")
    p.add_argument("--rate", type=float, default=500.0, help="cycle rate [Hz]")
    p.add_argument("--bitrate", type=float, default=1e6, help="nominal bit rate [bit/s]")
    p.add_argument("--fd", action="store_true", help="PDOs as CAN FD frames")
    p.add_argument("--data-bitrate", type=float, default=0.0, help="CAN FD data bit rate [bit/s]")
    p.add_argument("--tpdo2", action="store_true", help="add TPDO2 (velocity, force)")
    p.add_argument("--tpdo2-every", type=int, default=1, help="TPDO2 every N SYNCs")
    p.add_argument("--heartbeat-ms", type=float, default=100.0, help="heartbeat period [ms]")
    p.add_argument("--ceiling", type=float, default=70.0, help="load ceiling [%%]")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil busload`; the exit code."""
    from stewart_hil.experiments.busload import run_busload

    return run_busload(args)
