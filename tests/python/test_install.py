"""The rig as other projects use it: `cmake --install` of the build under test into a prefix, a
tiny consumer project (tests/install/consumer) configured with find_package(stewart_hil) and
linked against stewart::model, stewart::config and stewart::can_protocol; the installed
executables find the installed rig files; and the Python package installs with `pip install .`
into a fresh venv, where `stewart-hil` works."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import venv
from pathlib import Path

from stewart_hil import can_codec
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


def test_pip_install_into_a_fresh_venv_gives_a_working_cli(tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    _run([py, "-m", "pip", "install", "-q", ROOT])
    # Not the source tree's package: the venv's own copy, run from elsewhere.
    where = _run([py, "-c", "import stewart_hil; print(stewart_hil.__file__)"], cwd=tmp_path)
    assert str(env_dir) in where.stdout, where.stdout
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = _run([env_dir / "bin" / "stewart-hil", "--help"], cwd=tmp_path, env=env)
    for command in ("demo", "run", "report", "faults", "soak", "timing"):
        assert command in r.stdout, command
    # And it does real work: the report of a log, with the build's LCM types.
    sys.path.insert(0, str(Path(__file__).parent))
    from test_report import write_log

    log = tmp_path / "rig.lcmlog"
    write_log(log)
    env["STEWART_HIL_BIN"] = str(bin_dir())
    r = _run([env_dir / "bin" / "stewart-hil", "report", log, "--out", tmp_path / "rep"], env=env)
    assert "tracking error (leg length): rms 0.82 um" in r.stdout, r.stdout
