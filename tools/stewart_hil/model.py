"""Python access to the C++ model through the `stewart-model` command (JSON on stdout).

Tools and tests use the very same model as the controller and the plant; nothing is re-derived here.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_hil.errors import HilError
from stewart_hil.paths import binary


class ModelCommandError(HilError):
    """stewart-model refused its input or failed; carries its exit code and message."""

    def __init__(self, args: Sequence[str], returncode: int, stderr: str) -> None:
        self.returncode = returncode
        self.stderr = stderr.strip()
        super().__init__(f"stewart-model {' '.join(args)}: exit {returncode}: {self.stderr}")


def _nums(values: Sequence[float]) -> list[str]:
    return [repr(float(v)) for v in values]


def run_model(args: Sequence[str], params_file: Path | None = None, timeout_s: float = 60.0) -> str:
    """Runs stewart-model with `args` and returns its stdout; raises ModelCommandError. The
    model is the shipped rig file's nominal one, or `params_file`'s (stewart-model --params).
    The same question asked again in this process (same arguments, same parameter file
    contents, same binary) is answered from memory: the model is deterministic, and in the test
    guest one call costs most of a second."""
    exe = binary("stewart-model")
    key = (str(exe), exe.stat().st_mtime_ns, tuple(args), params_file)
    if params_file is None:
        return _run_model(*key, None, timeout_s)
    try:
        params_text = Path(params_file).read_bytes()
    except OSError:  # stewart-model itself names what is wrong with the file
        return _run_model.__wrapped__(*key, None, timeout_s)
    return _run_model(*key, params_text, timeout_s)


@functools.lru_cache(maxsize=256)
def _run_model(
    exe: str,
    exe_mtime_ns: int,
    args: tuple[str, ...],
    params_file: Path | None,
    params_text: bytes | None,
    timeout_s: float,
) -> str:
    cmd = [exe]
    if params_file is not None:
        cmd += ["--params", str(params_file)]
    cmd += list(args)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
    if proc.returncode != 0:
        raise ModelCommandError(list(args), proc.returncode, proc.stderr)
    return proc.stdout


def query(args: Sequence[str], params_file: Path | None = None) -> dict[str, Any]:
    """Runs a JSON-printing subcommand; lists become numpy arrays."""
    raw = json.loads(run_model(args, params_file))
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in raw.items()}


def params(params_file: Path | None = None) -> dict[str, Any]:
    """The parameter set (keys a, b, m_p, r_p, I_p, m_d, m_u, r_d, r_u, I_d, I_u, c_p, c_s, g)."""
    return query(["params"], params_file)


def ik(pose: Sequence[float], params_file: Path | None = None) -> dict[str, Any]:
    """Leg lengths L [m] and Jacobian H at pose [m, rad]."""
    return query(["ik", "--pose", *_nums(pose)], params_file)


def fk(lengths: Sequence[float], params_file: Path | None = None) -> dict[str, Any]:
    """The pose [m, rad] with these leg lengths [m] (Newton-Raphson from the home pose), and
    whether it converged."""
    return query(["fk", "--lengths", *_nums(lengths)], params_file)


def statics(pose: Sequence[float], params_file: Path | None = None) -> dict[str, Any]:
    """Leg forces f [N] holding the pose at rest."""
    return query(["statics", "--pose", *_nums(pose)], params_file)


def simulate(
    pose: Sequence[float],
    twist: Sequence[float],
    forces: Sequence[float],
    duration_s: float,
    dt_s: float,
    stiffness_n_per_m: float | None = None,
    gravity_m_s2: float | None = None,
    frictionless: bool = False,
    params_file: Path | None = None,
) -> dict[str, np.ndarray]:
    """Runs `stewart-model simulate`; returns one numpy column per CSV header field."""
    args = ["simulate", "--pose", *_nums(pose), "--twist", *_nums(twist)]
    args += ["--forces", *_nums(forces), "--duration", repr(duration_s), "--dt", repr(dt_s)]
    if stiffness_n_per_m is not None:
        args += ["--stiffness", repr(stiffness_n_per_m)]
    if gravity_m_s2 is not None:
        args += ["--gravity", repr(gravity_m_s2)]
    if frictionless:
        args.append("--no-friction")
    text = run_model(args, params_file, timeout_s=600.0)
    reader = csv.reader(io.StringIO(text))
    header = next(reader)
    rows = np.array([[float(v) for v in row] for row in reader])
    return {name: rows[:, i] for i, name in enumerate(header)}


def open_loop_rate(pose: Sequence[float], params_file: Path | None = None) -> float:
    """The fastest growth of the open loop at rest at `pose` [1/s]: the largest real part of the
    eigenvalues of the platform linearised there with its static forces held."""
    f = statics(pose, params_file)["f"]
    lin = query(["linearize", "--pose", *_nums(pose), "--forces", *_nums(f)], params_file)
    return float(lin["max_real"])


def dynamics(
    pose: Sequence[float], twist: Sequence[float], params_file: Path | None = None
) -> dict[str, Any]:
    """L, Ldot, H, J, eta, A, B at (pose [m, rad], twist [m/s, rad/s])."""
    return query(["dynamics", "--pose", *_nums(pose), "--twist", *_nums(twist)], params_file)
