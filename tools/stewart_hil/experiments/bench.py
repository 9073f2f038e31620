"""`stewart-hil bench`: builds the release preset and runs the Google Benchmark programs.

The figures in docs/benchmarks.md come from this command; it prints the table and keeps a JSON copy
under results/bench/.
"""

from __future__ import annotations

import subprocess
import time

from stewart_hil.build import build_preset
from stewart_hil.paths import PRESET_DIRS, RESULTS_DIR, ROOT

PROGRAMS = ("model_bench", "control_bench", "can2lcm_bench")


def run_bench(repetitions: int = 10, min_time_s: float = 0.2) -> int:
    """Runs every benchmark program of the release build; returns the worst exit code."""
    build_preset("release")
    out = RESULTS_DIR / "bench" / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    worst = 0
    for prog in PROGRAMS:
        exe = ROOT / PRESET_DIRS["release"] / "bin" / prog
        cmd = [
            str(exe),
            f"--benchmark_repetitions={repetitions}",
            "--benchmark_report_aggregates_only=true",
            f"--benchmark_min_time={min_time_s}",
            f"--benchmark_out={out / (prog + '.json')}",
            "--benchmark_out_format=json",
        ]
        print(f"=== {' '.join(cmd)}", flush=True)
        worst = max(worst, subprocess.run(cmd, check=False).returncode)
    print(f"wrote {out}")
    return worst
