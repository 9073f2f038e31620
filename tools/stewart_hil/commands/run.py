"""`stewart-hil run`: plant, controller and LCM logger on vcan; summary, log, plots."""

from __future__ import annotations

import argparse
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("run", help="plant, controller and LCM logger on vcan; summary, log, plots")
    p.add_argument("--trajectory", default="circle", help="hold, circle, step or a trajectory FILE")
    p.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    p.add_argument("--duration", type=float, default=4.0, help="seconds of trajectory time [s]")
    p.add_argument(
        "--clock",
        choices=("auto", "realtime", "lockstep"),
        default="auto",
        help="auto: realtime with native vcan, lockstep in the TCG guest",
    )
    p.add_argument("--rate", type=float, help="control rate [Hz] (default: the rig file's)")
    p.add_argument("--config", type=Path, help="rig file (default: config/rig.toml)")
    p.add_argument("--scenario", type=Path, help="plant scenario (config/scenarios/*.toml)")
    p.add_argument(
        "--faults",
        type=Path,
        help="fault rules (docs/fault-bridge.md): the plant on vcan1, stewart-faultbridge between",
    )
    p.add_argument("--out", type=Path, help="output directory (default: results/run/<time>)")
    p.add_argument(
        "--no-plots",
        action="store_true",
        help="summary, log and CSV without the PNGs (about 100 s less per run in the TCG guest)",
    )
    p.add_argument(
        "--can",
        metavar="IFACE",
        help="run here on this CAN interface (checked: exists, up, CAN, the rig file's bitrate); "
        "default: the rig's own vcan0, in the test guest or a namespace where needed",
    )
    p.add_argument(
        "--drives",
        choices=("plant", "external"),
        default="plant",
        help="plant: stewart-plant emulates the drives (default); external: drives the rig does "
        "not start, on --can (or the rig file's bus.interface): no plant, no guest, no namespace",
    )
    p.add_argument(
        "--configure-only",
        action="store_true",
        help="stewart-controller --configure-only on the interface: boot, SDO plan with "
        "read-back, NMT start, no enable; one JSON line per node",
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the run to Foxglove while it runs (stewart-hil live): ws://127.0.0.1:PORT",
    )
    p.add_argument("--live-port", type=int, default=8765, metavar="PORT", help="--live's port")
    p.add_argument(
        "--live-wait",
        action="store_true",
        help="with --live: start the rig only once a Foxglove client has subscribed to /tf, "
        "so it sees the run from its first cycle",
    )
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil run`; the exit code."""
    from stewart_hil.rig.run import RunOptions, run_rig

    return run_rig(
        RunOptions(
            trajectory=args.trajectory,
            outer_loop=args.outer_loop,
            duration_s=args.duration,
            clock=args.clock,
            rate_hz=args.rate,
            config=args.config,
            scenario=args.scenario,
            faults=args.faults,
            out=args.out,
            plots=not args.no_plots,
            can=args.can,
            drives=args.drives,
            configure_only=args.configure_only,
            live_port=args.live_port if args.live or args.live_wait else None,
            live_wait=args.live_wait,
        )
    )
