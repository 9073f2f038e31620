"""Where the project's data and the binaries of the build under test are.

Data (the DBC, the EDS, the LCM types' sources, the rig files): $STEWART_HIL_DATA (a directory
laid out as an install's share/stewart_hil: can_protocol/, config/), else the package's own
data/ (in the source tree links to can_protocol/ and config/, in an installed wheel copies).
Binaries: $STEWART_HIL_BIN (the bin/ directory of the build under test; ./hil sets it), else the
source tree's build/bin, else (an installed package) the PATH.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

from stewart_hil.errors import HilError

_PACKAGE = Path(__file__).resolve().parent
_TREE = _PACKAGE.parents[1]
# Run from a source tree (editable install or the clone's PYTHONPATH), or installed elsewhere.
IN_SOURCE_TREE = (_TREE / "CMakeLists.txt").is_file() and (_TREE / "tools" / "stewart_hil").is_dir()
# The source tree; for an installed package the working directory (results/, .cache/ go there).
ROOT = _TREE if IN_SOURCE_TREE else Path.cwd()
DATA_DIR = Path(os.environ.get("STEWART_HIL_DATA") or _PACKAGE / "data")
CONFIG_DIR = DATA_DIR / "config"
CAN_PROTOCOL_DIR = DATA_DIR / "can_protocol"
RESULTS_DIR = ROOT / "results"
# Matplotlib's config and font cache, kept across processes and mounted writable in the test
# guest (vm.run_in_vm): a fresh directory per process made each one build the font cache, 30 s
# of each guest process that imports matplotlib (81.8 s instead of 52.2 s, docs/benchmarks.md).
MPL_CONFIG_DIR = ROOT / ".cache" / "matplotlib"
PRESET_DIRS = {"default": "build", "asan": "build-asan", "release": "build-release"}


class MissingBinaryError(HilError):
    """A project executable is not where the build under test should have put it."""


class MissingDependencyError(HilError):
    """A Python package an optional part needs (an extra of pyproject.toml) is not installed."""


def within(path: Path, base: Path) -> Path:
    """`path` relative to `base` where it lies inside it (both resolved), else as given: how a
    run folder names its files, and how a command shows a folder under the checkout."""
    p, b = Path(path).resolve(), Path(base).resolve()
    return p.relative_to(b) if p.is_relative_to(b) else Path(path)


def require(module: str, extra: str) -> object:
    """`module` imported, or MissingDependencyError naming the extra that brings it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingDependencyError(
            f"{module} is not installed ({e}): it comes with the [{extra}] extra, "
            f"pip install 'stewart-hil[{extra}]' (./hil installs every extra)"
        ) from e


def bin_dir() -> Path:
    """The bin/ directory of the build under test: $STEWART_HIL_BIN, else the source tree's
    build/bin, else the directory of stewart-controller on the PATH (an installed prefix)."""
    env = os.environ.get("STEWART_HIL_BIN")
    if env:
        return Path(env)
    if IN_SOURCE_TREE:
        return ROOT / PRESET_DIRS["default"] / "bin"
    found = shutil.which("stewart-controller")
    return Path(found).resolve().parent if found else Path("/nonexistent/stewart-hil/bin")


def binary(name: str) -> Path:
    """Path of project executable `name`; raises MissingBinaryError naming where it looked."""
    path = bin_dir() / name
    if not path.is_file() or not os.access(path, os.X_OK):
        raise MissingBinaryError(
            f"{name}: not found at {path} (build it with ./hil build, install it with cmake "
            "--install onto the PATH, or point STEWART_HIL_BIN at the bin/ directory of a build "
            "or an installed prefix)"
        )
    return path


def data_file(relative: str) -> Path:
    """A file of the data directory (DATA_DIR); MissingBinaryError naming where it looked."""
    path = DATA_DIR / relative
    if not path.is_file():
        raise MissingBinaryError(
            f"{relative}: not found under {DATA_DIR} (set STEWART_HIL_DATA to an installed "
            "prefix's share/stewart_hil, or reinstall the package)"
        )
    return path


def lcm_python_dir() -> Path:
    """The Python modules of the LCM types: the build under test's (<build>/lcm_python), else
    made here with the lcm package's lcm-gen from DATA_DIR's .lcm files, once per version of
    them (a cache under ~/.cache/stewart_hil)."""
    built = bin_dir().parent / "lcm_python"
    if (built / "stewart_lcm" / "__init__.py").is_file():
        return built
    sources = sorted((CAN_PROTOCOL_DIR / "lcm").glob("*.lcm"))
    if not sources:
        raise MissingBinaryError(f"stewart_lcm: no LCM types under {CAN_PROTOCOL_DIR / 'lcm'}")
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    out = cache / "stewart_hil" / f"lcm_python-{digest}"
    if (out / "stewart_lcm" / "__init__.py").is_file():
        return out
    import lcm

    gen = Path(lcm.__file__).parent.parent / "bin" / "lcm-gen"
    if not gen.is_file():
        raise MissingBinaryError(f"lcm-gen not found at {gen} (the lcm package ships it)")
    tmp = out.with_name(out.name + f".tmp{os.getpid()}")
    r = subprocess.run(
        [str(gen), "--python", "--ppath", str(tmp), *map(str, sources)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        raise MissingBinaryError(f"lcm-gen failed on {CAN_PROTOCOL_DIR / 'lcm'}: {r.stderr}")
    try:
        tmp.rename(out)
    except OSError:  # another process made it first
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def import_lcm_types() -> object:
    """The generated `stewart_lcm` package (lcm_python_dir)."""
    import importlib
    import sys

    path = str(lcm_python_dir())
    if path not in sys.path:
        sys.path.insert(0, path)
    return importlib.import_module("stewart_lcm")


def other_version(lcm_type: type, data: bytes) -> bool:
    """An encoded message whose fingerprint (its first 8 bytes) is not `lcm_type`'s: the type as
    another version of the rig wrote it (an older log), not damage."""
    return data[:8] != lcm_type._get_packed_fingerprint()


def use_mpl_config_dir() -> None:
    """Sets MPLCONFIGDIR to MPL_CONFIG_DIR unless it is set; a temporary directory where that
    cannot be written (a read-only clone), as matplotlib would make with a warning."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    try:
        MPL_CONFIG_DIR.mkdir(parents=True, exist_ok=True)
        writable = os.access(MPL_CONFIG_DIR, os.W_OK)
    except OSError:
        writable = False
    if writable:
        os.environ["MPLCONFIGDIR"] = str(MPL_CONFIG_DIR)
    else:
        import tempfile

        os.environ["MPLCONFIGDIR"] = tempfile.mkdtemp(prefix="mpl-")


def warm_mpl_cache() -> None:
    """Builds matplotlib's font cache in MPL_CONFIG_DIR here, where it takes seconds, before a
    guest whose processes would each take half a minute for it (no-op once it exists)."""
    import sys

    if list(MPL_CONFIG_DIR.glob("fontlist-*.json")):
        return
    MPL_CONFIG_DIR.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MPLCONFIGDIR": str(MPL_CONFIG_DIR)}
    cmd = [sys.executable, "-c", "import matplotlib.font_manager"]
    subprocess.run(cmd, env=env, capture_output=True, timeout=300, check=False)


def rig_settings(rig_file: Path | None = None, overrides: tuple[str, ...] = ()) -> dict:
    """The rig file (default config/rig.toml) as the config loader reads it, with `overrides`
    ("section.key=value"): `stewart-model rig --json`'s object, whose "resolved" holds every
    key with the value the tools use (the file's, the overrides', the defaults). The one reader
    of rig files; ValueError with the loader's message when it refuses one."""
    return dict(_rig_settings(str(Path(rig_file or CONFIG_DIR / "rig.toml").resolve()), overrides))


@functools.lru_cache(maxsize=64)
def _rig_settings(rig_file: str, overrides: tuple[str, ...]) -> dict:
    cmd = [str(binary("stewart-model")), "rig", "--config", rig_file]
    for o in overrides:
        cmd += ["--set", o]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    if r.returncode != 0:
        raise ValueError(r.stderr.strip() or f"stewart-model rig exited {r.returncode}")
    return json.loads(r.stdout)


def rig_leaf_paths(resolved: dict, prefix: str = "") -> list[str]:
    """Every value's dotted path in the loader's resolved view ("control.pd.xi", ...)."""
    out: list[str] = []
    for k, v in resolved.items():
        path = f"{prefix}.{k}" if prefix else k
        out += rig_leaf_paths(v, path) if isinstance(v, dict) else [path]
    return out


def rig_key(name: str, resolved: dict) -> str:
    """The dotted path of the rig-file key `name` ("rate_hz" -> "control.rate_hz"); a dotted
    name is taken as it is. ValueError unless exactly one key of the file has that name."""
    if "." in name:
        return name
    found = [p for p in rig_leaf_paths(resolved) if p.rsplit(".", 1)[-1] == name]
    if len(found) != 1:
        raise ValueError(f"config/rig.toml: key {name} not found exactly once ({found or 'none'})")
    return found[0]


def write_rig_variant(out_dir: Path, values: dict[str, str]) -> Path:
    """config/rig.toml with `values` (rig-file keys, by name or dotted path, values as TOML
    text) as the config loader writes it (`stewart-model rig --set ... --write`: validated, no
    text edited), to out_dir/rig.toml next to the paper.toml it names; model files the values
    name (e.g. a true model) must be in out_dir. ValueError for an unknown key or a refused
    value."""
    out_dir.mkdir(parents=True, exist_ok=True)
    resolved = rig_settings()["resolved"]
    sets = [f"{rig_key(k, resolved)}={v}" for k, v in values.items()]
    shutil.copyfile(CONFIG_DIR / "paper.toml", out_dir / "paper.toml")
    path = out_dir / "rig.toml"
    shutil.copyfile(CONFIG_DIR / "rig.toml", path)
    cmd = [str(binary("stewart-model")), "rig", "--config", str(path), "--write", str(path)]
    for x in sets:
        cmd += ["--set", x]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    if r.returncode != 0:
        raise ValueError(r.stderr.strip() or f"stewart-model rig exited {r.returncode}")
    return path


def run_sil_variant(
    out_dir: Path,
    values: dict[str, str],
    args: list[str],
    sil: str | None = None,
    timeout_s: float = 600.0,
) -> subprocess.CompletedProcess[str]:
    """stewart-sil (`sil`, default the build under test's) on config/rig.toml with `values`
    replaced, written to out_dir (write_rig_variant; a file the variant names, e.g. a true
    model, must be there), with `args`; the finished process, its stdout the JSON summary."""
    cfg = write_rig_variant(out_dir, values)
    cmd = [sil or str(binary("stewart-sil")), "--config", str(cfg), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)


def restore_stop_signals() -> None:
    """SIGINT back to its default where this process inherited it ignored (a shell's background
    job, nohup): a handler is reset at exec, an ignored signal is not, so every process started
    from here would otherwise ignore the "SIGINT first" of a safe stop."""
    import signal

    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_IGN:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
