"""The rig as other projects use it: `cmake --install` of the build under test into a prefix, a
tiny consumer project (tests/install/consumer) configured with find_package(stewart_hil) and
linked against stewart::model, stewart::config and stewart::can_protocol; the installed
executables find the installed rig files and their libraries (RUNPATH $ORIGIN/../lib); a prefix
copied elsewhere and the package installed from a wheel work with the clone hidden."""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

from stewart_hil.logs import can_codec
from stewart_hil.paths import ROOT, bin_dir

CONSUMER = ROOT / "tests" / "install" / "consumer"


def _run(cmd: list, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=600, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))}:\n{r.stdout}\n{r.stderr}"
    return r


def _install(prefix: Path) -> None:
    _run(["cmake", "--install", bin_dir().parent, "--prefix", prefix])


def test_a_consumer_project_builds_against_the_installed_package(tmp_path):
    prefix = tmp_path / "prefix"
    _install(prefix)
    for f in (
        "lib/cmake/stewart_hil/stewart_hilConfig.cmake",
        "include/stewart/model/model.hpp",
        "include/stewart/can/codec.hpp",
        "include/stewart/controller/controller.hpp",
        "share/stewart_hil/can_protocol/stewart.dbc",
        "share/stewart_hil/can_protocol/drive.eds",
        "share/stewart_hil/can_protocol/lcm/controller_status_t.lcm",
        "share/stewart_hil/config/rig.toml",
        "bin/stewart-controller",
        "bin/stewart-plant",
    ):
        assert (prefix / f).is_file(), f
    build = tmp_path / "consumer"
    _run(["cmake", "-S", CONSUMER, "-B", build, "-G", "Ninja", f"-DCMAKE_PREFIX_PATH={prefix}"])
    _run(["cmake", "--build", build])
    out = _run([build / "consumer"]).stdout.splitlines()
    # The home leg lengths equal the build's own stewart-model's, bit for bit (%.17g).
    home = ["--pose", 0, 0, 0.395, 0, 0, 0]
    ik = json.loads(_run([bin_dir() / "stewart-model", "ik", *home]).stdout)
    assert [float(v) for v in out[0].split()[1:]] == ik["L"]
    # The RPDO1 the installed codec encoded (and the installed memory bus carried) is the one
    # the Python codec, built on the DBC, encodes.
    cob, data = can_codec.encode("rpdo1", node=3, controlword=0x000F, target_force=-250)
    assert out[1] == f"rpdo1 {cob:03X} " + " ".join(f"{b:02X}" for b in data)


def test_installed_executables_use_the_installed_rig_files(tmp_path):
    """The prefix's share/stewart_hil/config comes before the source tree's: a changed
    platform mass in the installed paper.toml shows in the installed stewart-model."""
    prefix = tmp_path / "prefix"
    _install(prefix)
    paper = prefix / "share/stewart_hil/config/paper.toml"
    text = paper.read_text()
    changed, n = re.subn(r"(?m)^mass_kg = 40\.0 ", "mass_kg = 41.5 ", text)
    assert n == 1, "paper.toml has no 'mass_kg = 40.0' line"
    paper.write_text(changed)
    params = json.loads(_run([prefix / "bin/stewart-model", "params"]).stdout)
    assert params["m_p"] == 41.5
    assert json.loads(_run([bin_dir() / "stewart-model", "params"]).stdout)["m_p"] == 40


def _moved_prefix(tmp_path: Path) -> Path:
    """An installed prefix copied to another path, the original removed."""
    prefix = tmp_path / "prefix"
    _install(prefix)
    moved = tmp_path / "elsewhere" / "stewart"
    shutil.copytree(prefix, moved, symlinks=True)
    shutil.rmtree(prefix)
    return moved


def _hidden_clone(script: str, env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    """`script` (sh) in a mount namespace where the clone is an empty tmpfs: nothing of the
    source tree, its .venv or its builds can be found, whatever a path points at."""
    cmd = [
        "unshare",
        "--mount",
        "--propagation",
        "private",
        "sh",
        "-ec",
        f"mount -t tmpfs tmpfs {ROOT}\n{script}",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=cwd)
    assert r.returncode == 0, f"{script}\n{r.stdout}\n{r.stderr}"
    return r


def test_installed_executables_find_liblcm_in_the_prefix():
    """RUNPATH $ORIGIN/../lib, and the lcm wheel's liblcm installed beside them (the build's
    own binaries keep their build tree RUNPATH)."""
    with tempfile.TemporaryDirectory() as d:
        prefix = Path(d)
        _install(prefix)
        for exe in ("stewart-controller", "stewart-plant", "stewart-can2lcm", "stewart-sil"):
            dyn = _run(["readelf", "-d", prefix / "bin" / exe]).stdout
            runpath = re.search(r"R(UN)?PATH.*\[(.*)\]", dyn)
            assert runpath and runpath.group(2) == "$ORIGIN/../lib", (exe, dyn)
        assert (prefix / "lib" / "liblcm.so.1").is_file()


def test_a_moved_prefix_and_a_wheel_run_without_the_clone(tmp_path):
    """The prefix copied elsewhere and the package installed from a wheel (not editable) into
    a fresh venv, then, with the clone hidden and a bare environment: the executables run, the
    CLI finds its data as package data and the binaries on the PATH, and does real work (a
    plan check, a report, a sweep) from another directory."""
    moved = _moved_prefix(tmp_path)
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    _run([py, "-m", "pip", "install", "-q", ROOT])
    sys.path.insert(0, str(Path(__file__).parent))
    from test_report import write_log

    work = tmp_path / "work"
    work.mkdir()
    write_log(work / "rig.lcmlog")
    home = tmp_path / "home"
    home.mkdir()
    env = {"PATH": f"{moved}/bin:{env_dir}/bin:/usr/sbin:/usr/bin:/sbin:/bin", "HOME": str(home)}
    # Without the [plots] extra a report names the extra, and loses nothing but the plots.
    cmd = [env_dir / "bin" / "stewart-hil", "report", "rig.lcmlog", "--out", "rep"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=work, timeout=300)
    assert r.returncode == 2 and "[plots] extra" in r.stderr and "Traceback" not in r.stderr, r
    assert json.loads((work / "rep" / "summary.json").read_text())["cycles"] > 0
    _run([py, "-m", "pip", "install", "-q", f"{ROOT}[plots]"])
    script = f"""
test ! -e {ROOT}/CMakeLists.txt
stewart-hil --help > help.txt
STEWART_HIL_BIN={moved}/bin stewart-hil model params > params.json
stewart-controller --print-plan > plan.json
stewart-sil --trajectory circle --duration 0.2 > sil.json
python -c 'import stewart_hil.paths as p; print(p.DATA_DIR); print(p.ROOT); print(p.bin_dir())'
eds=$(python -c 'import stewart_hil.paths as p; print(p.CAN_PROTOCOL_DIR / "drive.eds")')
stewart-hil drives check --eds "$eds" > check.txt
stewart-hil report rig.lcmlog --out rep > report.txt
stewart-hil sweep --param outer_loop=lqr,pd --param duration_s=0.2 --jobs 1 --out sweep > sweep.txt
"""
    r = _hidden_clone(script, env, work)
    data_dir, root, bins = r.stdout.splitlines()[-3:]
    assert data_dir.startswith(str(env_dir)) and data_dir.endswith("stewart_hil/data"), data_dir
    assert root == str(work) and bins == str(moved / "bin"), (root, bins)
    help_text = (work / "help.txt").read_text()
    for command in ("demo", "run", "report", "faults", "soak", "timing", "drives"):
        assert command in help_text, command
    assert json.loads((work / "params.json").read_text())["m_p"] == 40
    plan = json.loads((work / "plan.json").read_text())
    assert len(plan["nodes"]) == 6 and len(plan["nodes"][0]["rows"]) == 32
    assert json.loads((work / "sil.json").read_text())["state"] == "stopped"
    assert "verdict: every required row passes" in (work / "check.txt").read_text()
    # The LCM types made from the packaged .lcm files (no build here to take them from).
    assert "tracking error (leg length): rms 0.82 um" in (work / "report.txt").read_text()
    assert list((home / ".cache" / "stewart_hil").glob("lcm_python-*/stewart_lcm"))
    rows = list(csv.DictReader((work / "sweep" / "runs.csv").open()))
    assert sorted(row["outer_loop"] for row in rows) == ["lqr", "pd"], rows
