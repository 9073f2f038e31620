"""`stewart-hil busload`: the worst-case bus load of the rig's cycle, computed by the C++
calculator the controller uses at start-up (stewart-busload), so there is one formula only."""

from __future__ import annotations

import argparse
import json
import subprocess

from stewart_hil.paths import binary


def busload(args: list[str]) -> dict:
    """Runs stewart-busload with `args`; returns its JSON."""
    r = subprocess.run([str(binary("stewart-busload")), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip())
    return json.loads(r.stdout)


def run_busload(a: argparse.Namespace) -> int:
    """Prints the per-frame times, the cycle, the load and the highest rate under the ceiling."""
    args = ["--drive-count", str(a.drive_count), "--rate", str(a.rate), "--bitrate", str(a.bitrate)]
    args += ["--heartbeat-ms", str(a.heartbeat_ms), "--ceiling", str(a.ceiling)]
    if a.fd:
        args += ["--fd", "--data-bitrate", str(a.data_bitrate)]
    if a.tpdo2:
        args += ["--tpdo2", "--tpdo2-every", str(a.tpdo2_every)]
    try:
        b = busload(args)
    except RuntimeError as e:
        print(f"stewart-hil busload: error: {e}")
        return 2
    print(b["summary"])
    print(
        f"  per frame [us]: SYNC {b['sync_us']:.1f}, RPDO1 {b['rpdo1_us']:.1f}, "
        f"TPDO1 {b['tpdo1_us']:.1f}, TPDO2 {b['tpdo2_us']:.1f}, heartbeat {b['heartbeat_us']:.1f}"
    )
    verdict = "fits" if b["fits"] else "EXCEEDS"
    print(
        f"  load {b['load_percent']:.2f} % {verdict} the {b['ceiling_percent']:.0f} % ceiling; "
        f"highest rate under it: {b['max_rate_hz']:.1f} Hz"
    )
    return 0 if b["fits"] else 1
