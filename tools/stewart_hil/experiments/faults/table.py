"""`stewart-hil faults`: the catalog run, its table (docs/fault-catalog.md) and plots."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from stewart_hil.paths import (
    RESULTS_DIR,
    ROOT,
)

from .case import Result
from .catalog import CASES, case
from .run import run_case_retrying
from .settings import IFACE


def _fmt(x: float | None, spec: str = ".0f") -> str:
    return "—" if x is None else format(x, spec)


def table(results: list[Result]) -> str:
    head = (
        "| case | injection | detected by | latency cycles (bound) | reaction | cycles to safe "
        "state | max excursion µm / mrad (bound µm) | recovered | frames lost | as expected |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in results:
        e = r.case.expect
        bound = f"{e.latency[0]}..{e.latency[1]}" if e.latency else "no reaction"
        if e.cause and not e.latency:
            bound = "any reaction"
        if e.latency and e.latency[0] == e.latency[1]:
            bound = str(e.latency[0])
        if r.action_slack:
            bound += f" + {r.action_slack} while the command ran"
        lat = f"{_fmt(r.latency, 'd') if r.latency is not None else '—'} ({bound})"
        counted = ", ".join(f"{k} {r.controller.get(k)}" for k in e.counters)
        detected = r.cause or (f"— (counted: {counted})" if counted else "—")
        if e.drift is not None and r.drift is not None and not r.cause:
            d, (node, total) = r.drift, e.drift
            detected = (
                f"— (not detectable: leg {node} truth {d['truth_m'] * 1e6:+.1f} um "
                f"({-total * 1e6:+.0f} +- {d['truth_tol_m'] * 1e6:.0f}), measured "
                f"{d['seen_m'] * 1e6:+.1f} um (+- {d['seen_tol_m'] * 1e6:.0f}), other legs "
                f"{d['others_m'] * 1e6:+.1f} um (+- {d['others_tol_m'] * 1e6:.0f}); the origin "
                f"moved {d['origin_m'] * 1e6:.0f} um, the model's forward kinematics "
                f"{d['model_origin_m'] * 1e6:.0f} um)"
            )
        if r.case.refusals:
            detected = f"refused before start: {r.refused} of {len(r.case.refusals)} files"
            lat = "— (before start)"
        exc = "—"
        if r.excursion_um is not None and r.excursion_mrad is None:
            exc = f"{r.excursion_um:.1f} (a leg, plant summary)"
        elif r.excursion_um is not None:
            exc = f"{r.excursion_um:.1f} / {r.excursion_mrad:.3f}"
            if r.brake_slips:
                exc += f" ({r.brake_slips} brake slips)"
        if r.bound_um is not None:
            exc += f" ({r.bound_um:.0f})"
        elif e.excursion_why and exc != "—":
            exc += " (none: below the table)"
        if r.free_leg_speed is not None and r.free_leg_band is not None:
            lo, hi = r.free_leg_band
            exc += f"; free leg at its brake {r.free_leg_speed:.3f} m/s ({lo:.3f}..{hi:.3f})"
        rec = "—" if r.recovered is None else ("yes" if r.recovered else "no")
        ok = "yes" if r.ok else "**no**: " + "; ".join(r.problems)
        lines.append(
            f"| {r.case.number} {r.case.name} | {r.case.injection} | {detected} | {lat} | "
            f"{'quick stop' if r.cause else 'none'} | {_fmt(r.safe_cycles, '.0f')} | {exc} | "
            f"{rec} | {r.kernel_drops} | {ok} |"
        )
    return head + "\n".join(lines) + "\n"


BEGIN, END = "<!-- fault catalog: begin (stewart-hil faults) -->", "<!-- fault catalog: end -->"


def write_doc(table_md: str, doc: Path) -> None:
    """Replaces the catalog block of `doc` (between BEGIN and END) with `table_md`."""
    text = doc.read_text()
    realtime = ", ".join(c.number for c in CASES if c.clock == "realtime")
    # The plots stay with the run (results/ is no part of a clone): the doc names no folder.
    block = (
        f"{BEGIN}\nMade by `./hil faults --write-docs` on {time.strftime('%Y-%m-%d')} (the test "
        f"guest, 50 Hz, lockstep but for cases {realtime} in realtime; plots next to the run's "
        f"`table.md`).\n\n{table_md}{END}"
    )
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    doc.write_text(text)


def run_catalog(numbers: list[str] | None, out: Path, repeat: int = 1) -> list[Result]:
    """Each chosen case `repeat` times (a false-alarm count: each repetition after the first
    goes to out/case-N/repeat-K)."""
    chosen = [case(n) for n in numbers] if numbers else CASES
    results = []
    runs = [(k, c) for k in range(repeat) for c in chosen]
    start = time.monotonic()
    for i, (k, c) in enumerate(runs, 1):
        t0 = time.monotonic()
        print(f"[{i} of {len(runs)}] case {c.number} {c.name} ...", flush=True)
        where = out / f"case-{c.number}" / (f"repeat-{k + 1}" if k else "")
        try:
            r = run_case_retrying(c, where)
        except RuntimeError as ex:
            r = Result(c, problems=[str(ex)])
        results.append(r)
        left = (time.monotonic() - start) / i * (len(runs) - i)  # at the mean pace so far
        print(
            f"case {c.number:>3} {c.name}: {'ok' if r.ok else 'NOT AS EXPECTED'} "
            f"(reaction {r.cause or 'none'}, latency {r.latency}, {time.monotonic() - t0:.0f} s)"
            + ("" if r.ok else ": " + "; ".join(r.problems))
            + (f"; {r.truth_missing} cycles without plant truth" if r.truth_missing else "")
            + (f"; about {left / 60:.0f} min left" if i < len(runs) else ""),
            flush=True,
        )
    return results


def main(cases: str | None, out: Path | None, write_docs: bool, repeat: int = 1) -> int:
    """`stewart-hil faults`: here where vcan0 and vcan1 exist, else in the test guest; writes
    out/table.md and the plots, and with `write_docs` the table into docs/fault-catalog.md.
    Returns 0 if every case met its expectation, 1 otherwise, 2 for an unknown case."""
    numbers = [n.strip() for n in cases.split(",")] if cases else None
    try:
        for n in numbers or []:
            case(n)
    except KeyError as e:
        print(f"stewart-hil faults: error: {e.args[0]}")
        return 2
    out = Path(out or RESULTS_DIR / "faults" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if Path(f"/sys/class/net/{IFACE}").exists():
        results = run_catalog(numbers, out, repeat)
        (out / "table.md").write_text(table(results))
        for r in results:
            if r.out and (r.out / f"case-{r.case.number}.png").exists():
                (r.out / f"case-{r.case.number}.png").replace(out / f"case-{r.case.number}.png")
        rc = 0 if all(r.ok for r in results) else 1
    else:
        from stewart_hil.paths import bin_dir
        from stewart_hil.rig.vm import run_in_vm

        print("stewart-hil faults: no vcan0 here; running the catalog in the test guest (TCG)")
        cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", sys.executable, "-m", "stewart_hil.cli"]
        cmd += ["faults", "--out", str(out), "--repeat", str(repeat)]
        cmd += ["--cases", cases] if cases else []
        rc = run_in_vm(cmd, rwdirs=[RESULTS_DIR.resolve(), out])
    if write_docs and (out / "table.md").exists():
        doc = ROOT / "docs" / "fault-catalog.md"
        try:
            write_doc((out / "table.md").read_text(), doc)
        except OSError as e:
            # In the test guest the repository is read-only: the table stays in `out`.
            print(
                f"stewart-hil faults: error: cannot write {doc} ({e.strerror}); the table is in "
                f"{out / 'table.md'}: run with --write-docs from the host to put it there",
                file=sys.stderr,
            )
            rc = rc or 2
    print((out / "table.md").read_text() if (out / "table.md").exists() else "no table written")
    print(f"table and plots: {out}")
    return rc
