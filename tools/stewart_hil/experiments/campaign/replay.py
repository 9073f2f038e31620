"""A violated run written out, read back and shrunk.

The file is a rules file stewart-sil takes as it is (`stewart-sil --faults FILE`): its header
lines start with `#% ` and together are a TOML document (the campaign's seed, the run, the
schedule, the violations and the digest of what stewart-sil reported), which a rules file
reads as comments. `stewart-hil campaign --replay FILE` runs the file's rules on the schedule of
its header and compares the digest: the same build gives the same bytes."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from stewart_hil import __version__
from stewart_hil.errors import HilError

from .schedule import Fault, from_dict, rules_toml
from .sil_run import Outcome, run_schedule

HEADER = "#% "


class ReplayError(HilError):
    """A replay file that cannot be replayed; says which file and why."""


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def write(path: Path, o: Outcome, seed: int, run: int, k: int, shrunk_from: int | None) -> Path:
    """Writes outcome `o` of run `run` (campaign `seed`, `k` faults a run) as a replay file;
    `shrunk_from`: the schedule's size before shrinking (None: not shrunk)."""
    meta = {
        "stewart_hil": __version__,
        "seed": seed,
        "run": run,
        "faults_per_run": k,
        "digest": o.digest,
        "violations": o.violations,
    }
    if shrunk_from is not None:
        meta["shrunk_from_faults"] = shrunk_from
    lines = ["[campaign]", *(f"{key} = {_toml_value(v)}" for key, v in meta.items())]
    for f in o.faults:
        lines += ["[[campaign.fault]]", f"family = {_toml_value(f.family)}", f"node = {f.node}"]
        lines += [f"from_sync = {f.from_sync}", f"until_sync = {f.until_sync}"]
        lines.append(f"params = {_toml_value(dict(f.params))}")
    head = (
        "# A fault campaign's run that violated its invariants: `stewart-hil campaign --replay "
        "THIS_FILE` runs it again\n# (the lines below starting with '#% ' are its record), "
        "`stewart-sil --faults THIS_FILE` takes its rules.\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + "".join(HEADER + x + "\n" for x in lines) + rules_toml(o.faults))
    return path


def read(path: Path) -> tuple[dict, list[Fault]]:
    """The header's record and schedule; ReplayError naming the file and what is wrong."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ReplayError(f"--replay {path}: cannot read it ({e.strerror})") from e
    head = "\n".join(x[len(HEADER) :] for x in text.splitlines() if x.startswith(HEADER))
    try:
        meta = tomllib.loads(head)["campaign"]
        faults = [from_dict(d) for d in meta.get("fault", [])]
    except (tomllib.TOMLDecodeError, KeyError, ValueError, TypeError) as e:
        raise ReplayError(
            f"--replay {path}: no campaign record in its '{HEADER.strip()}' lines ({e})"
        ) from e
    body = "\n".join(x for x in text.splitlines() if not x.startswith("#")) + "\n"
    if body.strip() != rules_toml(faults).strip():
        raise ReplayError(
            f"--replay {path}: its rules are not the ones its recorded schedule makes "
            "(edit the '#% [[campaign.fault]]' lines, not the rules)"
        )
    return meta, faults


def replay(path: Path, out: Path | None = None) -> tuple[dict, Outcome]:
    """Runs a replay file again; the recorded header and the new outcome. `out`: keep the
    run's CSV and JSON there."""
    meta, faults = read(path)
    return meta, run_schedule(faults, rules_file=path, out=out)


def _kinds(violations: list[str]) -> set[str]:
    return {v.split(":", 1)[0] for v in violations}


def shrink(
    o: Outcome, run: Callable[[list[Fault]], Outcome] = run_schedule, budget: int = 200
) -> tuple[Outcome, int]:
    """The smallest schedule found that still violates an invariant of the same kind as `o`'s,
    as hypothesis shrinks: drop faults one at a time while one can go, then narrow each window
    (halving, then a SYNC at a time from either end), until nothing smaller fails or `budget`
    runs are spent. Returns it and the runs it took."""
    want = _kinds(o.violations)
    best, tries = o, 0

    def fails(cand: list[Fault]) -> Outcome | None:
        nonlocal tries
        tries += 1
        r = run(cand)
        return r if _kinds(r.violations) & want else None

    changed = True
    while changed and tries < budget:
        changed = False
        for i in range(len(best.faults)):
            if len(best.faults) == 1 or tries >= budget:
                break
            r = fails(best.faults[:i] + best.faults[i + 1 :])
            if r:
                best, changed = r, True
                break
        if changed:
            continue
        for i, f in enumerate(best.faults):
            for cand_f in _narrower(f):
                if tries >= budget:
                    break
                r = fails(best.faults[:i] + [cand_f] + best.faults[i + 1 :])
                if r:
                    best, changed = r, True
                    break
            if changed:
                break
    return best, tries


def _narrower(f: Fault) -> list[Fault]:
    """Narrower windows of `f`, the boldest first."""
    w = f.width
    out = []
    if w > 1:
        out.append(replace(f, until_sync=f.from_sync + w // 2))
        out.append(replace(f, from_sync=f.until_sync - w // 2))
        out.append(replace(f, until_sync=f.until_sync - 1))
        out.append(replace(f, from_sync=f.from_sync + 1))
    return out
