"""Runs a command in a fresh network namespace prepared by tools/vm/hil-env.sh (the native HIL
path: vcan0 and LCM's loopback multicast exist only inside it); removed afterwards."""

from __future__ import annotations

import os
import subprocess

from stewart_hil.errors import HilError
from stewart_hil.rig.vm import HIL_ENV


class NetnsError(HilError):
    """The namespace could not be created (rights, iproute2)."""


def run_in_netns(cmd: list[str]) -> int:
    """Runs `cmd` inside a new namespace with vcan0 and lo multicast; returns its exit code."""
    name = f"stewart-hil-{os.getpid()}"
    r = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise NetnsError(f"ip netns add {name} failed (needs root): {r.stderr.strip()}")
    try:
        return subprocess.run(
            ["ip", "netns", "exec", name, "bash", str(HIL_ENV), *cmd], check=False
        ).returncode
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True, check=False)
