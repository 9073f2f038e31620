"""`stewart-hil live`: a Foxglove WebSocket view of a rig that is already running."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from stewart_hil.commands.common import Adder


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    from stewart_hil.rig.processes import LCM_URL
    from stewart_hil.viz.live import DEFAULT_PORT

    p = add(
        "live",
        help="serve a running rig's LCM traffic to Foxglove over WebSocket (ws://127.0.0.1:PORT)",
    )
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (the test guest listens on its own NIC, forwarded to the "
        "host's 127.0.0.1)",
    )
    p.add_argument(
        "--lcm",
        default=os.environ.get("LCM_DEFAULT_URL", LCM_URL),
        metavar="URL",
        help="the rig's LCM URL (must end with ttl=0)",
    )
    p.add_argument(
        "--config", type=Path, help="rig file whose geometry the scene draws (config/rig.toml)"
    )
    p.add_argument(
        "--wall-limit",
        type=float,
        metavar="S",
        help="a limit in seconds of wall time, then the stop SIGTERM gives (default: until "
        "SIGINT/SIGTERM)",
    )
    p.add_argument("--summary", type=Path, metavar="FILE", help="write the counts as JSON here")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil live`; the exit code."""
    from stewart_hil.viz.live import LiveOptions, serve

    return serve(
        LiveOptions(
            lcm_url=args.lcm,
            port=args.port,
            host=args.host,
            rig_file=args.config,
            wall_limit_s=args.wall_limit,
            summary=args.summary,
        )
    )
