#!/usr/bin/env python3
"""The compute budget (ctest `compute_budget`, docs/benchmarks.md "Instruction budget"): counts
the instructions of the tick (CtcController::step), the controller's intake of a cycle's frames
(Controller::onFrame) and the plant's period (Plant::onFrame) per cycle with callgrind, over the
fixed workload of compute_workload, and fails where one is above its budget in
compute_budget.json. The count is repeatable for the same binary whatever else the machine does;
the budget is the recorded count of this build (compiler, version, build type) plus the margin
the file derives. On a failure it prints the function's per-callee breakdown. With --worst-case
(ctest `compute_worst_case`) it counts every cycle of the circle, its fault paths and stalls, and
fails where a cycle's count is above the file's worst-case limit times the run's median.

  check_budget.py --workload build/bin/compute_workload --config config/rig.toml \\
      --budget tests/budget/compute_budget.json --build "GNU-12.2.0 RelWithDebInfo"
  ... --record     writes this build's counts into the budget file (a change that legitimately
                   raises the cost does so in the same commit, with the derivation)

Exit codes: 0 within budget, 1 over it (or the workload failed), 77 nothing to compare against
(no valgrind, or no budget recorded for this build): ctest reports that as skipped, and the CI,
where every test must run, fails on it. Python's standard library only."""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Each budgeted function: callgrind's --toggle-collect pattern (collect only inside it).
FUNCTIONS = {
    "tick": "stewart::control::CtcController::step(*",
    "intake": "stewart::controller::Controller::onFrame(*",
    "plant": "stewart::plant::Plant::onFrame(*",
}
SKIP = 77
# A workload run under callgrind takes 1-15 s here; one that takes this long does not end.
RUN_LIMIT_S = 300
# glibc picks memcpy's and libm's variants by the CPU's features (FMA, AVX2, ...): counted, they
# would differ between machines. These tunables make every machine take the baseline x86-64 ones.
GLIBC_TUNABLES = (
    "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F,-AVX512VL,-AVX512BW,-ERMS,-FSRM,-BMI1,"
    "-BMI2,-LZCNT,-MOVBE,-POPCNT,-SSE4_1,-SSE4_2,-SSSE3,-XSAVE,-XSAVEC"
)


def run_bounded(cmd: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """The command's run, or an error naming it after RUN_LIMIT_S (a workload that never ends:
    a run that does not finish, or a loop in the counted code that does not)."""
    try:
        return subprocess.run(
            cmd, capture_output=True, text=True, env=env, check=False, timeout=RUN_LIMIT_S
        )
    except subprocess.TimeoutExpired:
        sys.exit(f"check_budget: error: {' '.join(cmd)} did not end within {RUN_LIMIT_S} s")


def count(valgrind: str, workload: list[str], pattern: str, out: Path) -> tuple[int, dict]:
    """Instructions collected inside `pattern` over the workload, and the workload's JSON."""
    env = dict(os.environ, GLIBC_TUNABLES=GLIBC_TUNABLES)
    # Collected only inside `pattern`; the workload zeroes the counters before its measured
    # cycles and dumps them after (to `out`.1), so the boot and the ramp are not in it.
    cmd = [
        valgrind,
        "--tool=callgrind",
        "--collect-atstart=no",
        f"--toggle-collect={pattern}",
        f"--callgrind-out-file={out}",
        *workload,
    ]
    r = run_bounded(cmd, env)
    if "Possibly corrupted debuginfo" in r.stderr:
        # valgrind 3.19 reads DWARF up to version 4; clang 14 writes 5 by default.
        print(f"check_budget: valgrind cannot read the debug info of {workload[0]}: build it with")
        print("-gdwarf-4 (clang's default DWARF 5 is newer than this valgrind); nothing measured")
        sys.exit(SKIP)
    if r.returncode != 0:
        sys.exit(f"check_budget: error: {' '.join(cmd)} exited {r.returncode}:\n{r.stderr[-3000:]}")
    try:
        info = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        sys.exit(f"check_budget: error: the workload printed no JSON line:\n{r.stdout[-2000:]}")
    dump = out.with_name(out.name + ".1")
    text = dump.read_text() if dump.is_file() else ""
    m = re.search(r"^summary:\s+(\d+)", text, re.MULTILINE)
    if "Trigger: Client Request: measured cycles" not in text or not m:
        sys.exit(f"check_budget: error: {dump} is not the dump of the measured cycles")
    return int(m.group(1)), info


def breakdown(annotate: str | None, dump: Path, cycles: int, rows: int = 25) -> str:
    """The functions inside the budgeted one by inclusive instructions per cycle, the largest
    first (callgrind_annotate's table of `dump`; its callers above, at 100 %, left out)."""
    if annotate is None:
        return "(callgrind_annotate not found: no breakdown)"
    r = subprocess.run(
        [annotate, "--inclusive=yes", "--threshold=100", str(dump)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        return r.stderr
    table = r.stdout.split("file:function", 1)[-1].splitlines()
    out = [f"{'instructions/cycle':>19}  function (its own entry: file:function [object])"]
    for line in table:
        # "1,234 (12.3%)  path/file.cpp:ns::function(args) [object]"; rows without an object are
        # the parts of a function inlined from another file.
        m = re.match(r"\s*([\d,]+)\s+\(\s*([\d.]+)%\)\s+[^:]*:(.*) \[.*\]$", line)
        if not m or float(m.group(2)) >= 100.0:
            continue
        name = m.group(3) if len(m.group(3)) <= 140 else m.group(3)[:137] + "..."
        out.append(f"{int(m.group(1).replace(',', '')) / cycles:>19.1f}  {name}")
        if len(out) > rows:
            break
    return "\n".join(out)


# The worst-case runs (--worst-case): the circle, the fault paths on it, and stalls of the whole
# rig (the controller's coast over the lost periods: a cost that must not grow with the stall).
# Each event at 1.7 s, the circle at full speed (docs/plant.md "Scenarios"); node 3; a stall's
# TPDO1s of nodes 3-6 late in the cycle after it (docs/stalls.md). Per run: the scenario's
# event, and compute_workload's --stall.
WORST_CASE_RUNS = {
    "circle": ("", ""),
    "missing TPDO (2 cycles)": ('kind = "drop_tpdo"\nnode = 3\nduration_s = 0.004\n', ""),
    "position jump (FK restart, reaction)": (
        'kind = "encoder_jump"\nnode = 3\njump_m = 0.0065536\nduration_s = 0.003\n',
        "",
    ),
    "frozen encoder (reaction)": ('kind = "freeze_encoder"\nnode = 3\nduration_s = 1.0\n', ""),
    "drive fault (reaction)": ('kind = "drive_fault"\nnode = 3\ncode = 0x2310\n', ""),
    "stall of 1 period (coast)": ("", "1.7:1:3456"),
    "stall of 50 periods (coast)": ("", "1.7:50:3456"),
}
# The tick, and the controller's whole cycle: the SYNC and the coast over skipped periods
# (beginCycle), each frame's intake (onFrame), the law and the RPDOs (endCycle).
WORST_CASE_FUNCTIONS = {
    "tick": [FUNCTIONS["tick"]],
    "cycle": [
        "stewart::controller::Controller::beginCycle(*",
        FUNCTIONS["intake"],
        "stewart::controller::Controller::endCycle(*",
    ],
}


def per_cycle_counts(
    valgrind: str, workload: list[str], patterns: list[str], out: Path
) -> tuple[list[int], list[dict]]:
    """One count per cycle of an --each-cycle run (its dumps, combined in one file), collected
    inside any of `patterns`."""
    env = dict(os.environ, GLIBC_TUNABLES=GLIBC_TUNABLES)
    cmd = [valgrind, "--tool=callgrind", "--collect-atstart=no", "--combine-dumps=yes"]
    cmd += ["--dump-line=no", *(f"--toggle-collect={p}" for p in patterns)]
    cmd += [f"--callgrind-out-file={out}"]
    r = run_bounded([*cmd, *workload], env)
    if r.returncode != 0:
        sys.exit(f"check_budget: error: {' '.join(cmd)} exited {r.returncode}:\n{r.stderr[-3000:]}")
    counts, trigger = [], ""
    with out.open() as f:
        for line in f:
            if line.startswith("desc: Trigger:"):
                trigger = line
            elif line.startswith("summary:") and "Client Request" in trigger:
                counts.append(int(line.split()[1]))
    out.unlink()
    return counts, [json.loads(line) for line in r.stdout.splitlines()]


# The worst-case runs' trajectory time [s]: the events at 1.7 s and half a second after them (a
# reaction's safe stop ends its run sooner).
WORST_CASE_DURATION_S = 2.2


def worst_case(a: argparse.Namespace, folder: Path, limits: dict) -> int:
    """Median and max of each function's count per cycle over the runs, and where the max is
    (docs/compute-budget.md "The worst case"). Fails (1) where a max is above `limits`' goal
    times the run's median, unless the run's exception allows more (its ratio, recorded with
    why, times 1 + margin). The runs go one per CPU at a time (each is single-threaded)."""
    goal, margin = float(limits["goal"]), float(limits["margin"])
    exceptions = limits.get("exceptions", {})
    runs = {k: v for k, v in WORST_CASE_RUNS.items() if not a.runs or any(r in k for r in a.runs)}
    jobs = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        for i, (run, (event, stall)) in enumerate(runs.items()):
            workload = [a.workload, "--config", a.config, "--each-cycle"]
            workload += ["--duration", str(WORST_CASE_DURATION_S)]
            if event:
                scenario = folder / f"scenario{i}.toml"
                scenario.write_text(f"[[event]]\nat_s = 1.7\n{event}")
                workload += ["--scenario", str(scenario)]
            if stall:
                workload += ["--stall", stall]
            for name, patterns in WORST_CASE_FUNCTIONS.items():
                out = folder / f"each.{i}.{name}.out"
                jobs[run, name] = pool.submit(per_cycle_counts, a.valgrind, workload, patterns, out)
    print(f"build: {a.build}; instructions per cycle (cycles where the function ran)")
    head = f"{'run':<38} {'function':<6} {'cycles':>6} {'median':>8} {'max':>8} {'max/med':>7}"
    print(head + f" {'limit':>6}  the max's cycle")
    over = []
    for (run, name), job in jobs.items():
        counts, cycles = job.result()
        if len(counts) != len(cycles):
            sys.exit(f"check_budget: error: {len(counts)} dumps for {len(cycles)} cycles")
        ran = [(n, c) for n, c in zip(counts, cycles, strict=True) if n > 0]
        values = sorted(n for n, _ in ran)
        median = values[len(values) // 2]
        top, where = max(ran, key=lambda x: x[0])
        what = (
            f"k {where['k']}, t {where['t_s']:.3f} s, {where['state']}, FK "
            f"{where['fk_iterations']}, TPDO missing 0x{where['tpdo_missing']:02X}, "
            f"faults 0x{where['faults']:04X}"
        )
        allowed = exceptions.get(run, {}).get(name)
        limit = goal if allowed is None else max(goal, float(allowed["ratio"]) * (1.0 + margin))
        ratio = top / median
        verdict = "" if ratio <= limit else "  OVER"
        if ratio > limit:
            over.append(f"{run}: {name}")
        print(
            f"{run:<38} {name:<6} {len(ran):>6} {median:>8} {top:>8} {ratio:>7.2f} "
            f"{limit:>6.2f}  {what}{verdict}"
        )
    if over:
        print(f"\nover the worst-case limit ({goal:g} x the run's median): {'; '.join(over)}")
        return 1
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workload", required=True, help="compute_workload")
    p.add_argument("--config", required=True, help="the rig file it runs")
    p.add_argument("--budget", required=True, type=Path, help="compute_budget.json")
    p.add_argument("--build", required=True, help='"COMPILER-VERSION BUILD_TYPE"')
    p.add_argument("--valgrind", default=shutil.which("valgrind"))
    p.add_argument("--cycles", type=int, default=500, help="measured cycles (default: 500)")
    p.add_argument(
        "--slow-tick",
        type=int,
        default=0,
        help="the negative control: N multiply-adds more per reference evaluation in the tick",
    )
    p.add_argument(
        "--repeat", type=int, default=2, help="runs per function, their counts must be equal"
    )
    p.add_argument("--record", action="store_true", help="write this build's counts")
    p.add_argument(
        "--runs",
        type=lambda t: [x.strip() for x in t.split(",") if x.strip()],
        default=[],
        help="--worst-case: only the runs whose names contain one of these, comma separated",
    )
    p.add_argument("--keep", type=Path, help="keep the callgrind files in this folder")
    p.add_argument(
        "--worst-case",
        action="store_true",
        help="each cycle's count over the circle, its fault paths and stalls: median, max, "
        "where; fails where the max is above the budget file's worst_case limit",
    )
    a = p.parse_args()
    if not a.valgrind or not Path(a.valgrind).exists():
        print("check_budget: valgrind not found (./hil setup installs it): nothing measured")
        return SKIP
    annotate = shutil.which("callgrind_annotate") or shutil.which(
        "callgrind_annotate", path=str(Path(a.valgrind).parent)
    )
    budget = json.loads(a.budget.read_text())
    if a.worst_case:
        folder = Path(tempfile.mkdtemp(prefix="compute_budget."))
        try:
            return worst_case(a, folder, budget["worst_case"])
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    margin = float(budget["margin"])
    recorded = budget["builds"].get(a.build)
    workload = [a.workload, "--config", a.config, "--cycles", str(a.cycles)]
    if a.slow_tick:
        workload += ["--slow-tick", str(a.slow_tick)]
    folder = a.keep or Path(tempfile.mkdtemp(prefix="compute_budget."))
    folder.mkdir(parents=True, exist_ok=True)
    measured: dict[str, float] = {}
    over: list[str] = []
    print(f"build: {a.build}; margin {100 * margin:.1f} %; {a.cycles} cycles of the circle")
    print(f"{'function':<8} {'instructions/cycle':>19} {'recorded':>12} {'budget':>12}  verdict")
    for name, pattern in FUNCTIONS.items():
        out = folder / f"callgrind.{name}.out"
        totals = set()
        for _ in range(a.repeat):
            out.with_name(out.name + ".1").unlink(missing_ok=True)
            total, info = count(a.valgrind, workload, pattern, out)
            totals.add(total)
        if len(totals) > 1:
            # The premise of an instruction budget: the same binary and input, the same count.
            print(f"{name}: NOT REPEATABLE: {sorted(totals)} instructions in {a.repeat} runs")
            return 1
        per_cycle = total / info["cycles"]
        measured[name] = per_cycle
        if recorded is None or name not in recorded:
            print(f"{name:<8} {per_cycle:>19.1f} {'-':>12} {'-':>12}  (no budget recorded)")
            continue
        limit = recorded[name] * (1.0 + margin)
        verdict = "ok" if per_cycle <= limit else "OVER BUDGET"
        if per_cycle > limit:
            over.append(name)
        elif per_cycle < recorded[name] * (1.0 - margin):
            verdict = "ok (below the record by more than the margin: record it again)"
        print(f"{name:<8} {per_cycle:>19.1f} {recorded[name]:>12.1f} {limit:>12.1f}  {verdict}")
    for name in over:
        print(f"\n{name} ({FUNCTIONS[name]}) over budget; where its instructions go:")
        print(breakdown(annotate, folder / f"callgrind.{name}.out.1", a.cycles))
    if a.record:
        budget["builds"][a.build] = {k: round(v, 1) for k, v in measured.items()}
        a.budget.write_text(json.dumps(budget, indent=2) + "\n")
        print(f"recorded for {a.build} in {a.budget}")
        return 0
    if a.keep is None:
        shutil.rmtree(folder, ignore_errors=True)
    if over:
        return 1
    if recorded is None:
        print(f"check_budget: no budget recorded for {a.build} in {a.budget} (--record adds it)")
        return SKIP
    return 0


if __name__ == "__main__":
    sys.exit(main())
