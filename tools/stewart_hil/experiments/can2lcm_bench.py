"""`stewart-hil bench-can2lcm`: the CAN->LCM bridge's throughput on vcan.

At each offered load, stewart-can-pacer sends numbered frames in cycles of K (like the rig's
cycle) while stewart-can2lcm bridges them to LCM and lcm-logger records; the row gives what was
sent, bridged and logged and every drop. Runs here where vcan0 exists, else in the test guest.
The figures in docs/benchmarks.md come from this command.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from stewart_hil.paths import RESULTS_DIR, bin_dir, binary
from stewart_hil.rig.processes import (
    IFACE,
    LCM_URL,
    RigError,
    _settle,
    _stop,
    start_bridge,
    start_logger,
)

# (cycles per second, frames per cycle): 6,500 frames/s is the rig at 500 Hz (13 per cycle).
LOADS = ((500, 13), (1000, 13), (2000, 13), (4000, 13), (1000, 100), (1000, 200))
FRAMES_PER_LOAD_S = 2.0  # each load runs this long [s]


def _logged_frames(log: Path) -> int:
    from stewart_hil.logs import report

    s = report.read_log(log)
    return s.frames.n if s.frames is not None else 0


def _one(out: Path, rate: int, per_cycle: int) -> dict:
    frames = int(rate * per_cycle * FRAMES_PER_LOAD_S)
    d = out / f"{rate}x{per_cycle}"
    d.mkdir(parents=True, exist_ok=True)
    log = d / "bench.lcmlog"
    logger = start_logger(log, LCM_URL)
    try:
        bridge = start_bridge(d, LCM_URL)
        t0 = time.monotonic()
        pacer = subprocess.run(
            [str(binary("stewart-can-pacer")), "--can", IFACE, "--frames", str(frames)]
            + ["--rate", str(rate), "--per-cycle", str(per_cycle)],
            capture_output=True,
            text=True,
            timeout=600,
        )
        send_s = time.monotonic() - t0
        if pacer.returncode != 0:
            raise RigError(f"stewart-can-pacer failed ({pacer.returncode}): {pacer.stderr}")
        time.sleep(0.5)
        _stop(bridge)
        _settle(log, quiet_s=1.0)
    finally:
        _stop(logger)
    b = json.loads((d / "can2lcm.json").read_text())
    sent = json.loads(pacer.stdout)
    return {
        "offered_frames_per_s": rate * per_cycle,
        "frames_sent": sent["frames_sent"],
        "send_rate_frames_per_s": sent["frames_sent"] / send_s,
        "skipped_slots": sent["skipped_slots"],
        "bridged": b["frames"],
        "messages": b["messages"],
        "kernel_drops": b["kernel_drops"],
        "own_drops": b["own_drops"],
        "logged": _logged_frames(log),
    }


def _table(rows: list[dict]) -> str:
    head = "| offered [frames/s] | sent | send rate [frames/s] | bridged | LCM messages |"
    head += " kernel drops | own drops | logged |"
    lines = [head, "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['offered_frames_per_s']} | {r['frames_sent']} | "
            f"{r['send_rate_frames_per_s']:.0f} | {r['bridged']} | {r['messages']} | "
            f"{r['kernel_drops']} | {r['own_drops']} | {r['logged']} |"
        )
    return "\n".join(lines)


def run_bench_can2lcm(out: Path | None = None) -> int:
    """Every load of LOADS; prints the table and writes it (and JSON) under `out`."""
    out = (out or RESULTS_DIR / "bench-can2lcm" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if not Path(f"/sys/class/net/{IFACE}").exists():
        from stewart_hil.rig.vm import run_in_vm

        print("stewart-hil bench-can2lcm: no vcan0 here; measuring in the test guest (TCG)")
        cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", sys.executable, "-m", "stewart_hil.cli"]
        return run_in_vm([*cmd, "bench-can2lcm", "--out", str(out)], rwdirs=[out])
    rows = []
    for rate, k in LOADS:
        rows.append(_one(out, rate, k))
        print(json.dumps(rows[-1]), flush=True)
    table = _table(rows)
    env = Path("/proc/sys/kernel/osrelease").read_text().strip()
    text = f"stewart-can2lcm on {IFACE}, kernel {env}, {FRAMES_PER_LOAD_S} s per load\n\n{table}\n"
    (out / "table.md").write_text(text)
    (out / "rows.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(text)
    lost = [r for r in rows if r["logged"] != r["frames_sent"] or r["kernel_drops"]]
    return 1 if lost and rows[0] in lost else 0
