"""Every C++ tool's command line (CLI11 through stewart::cli, config/cli): --help prints the
usage and exits 0, --version prints "NAME VERSION" (the project's version from pyproject.toml,
which CMake's project() carries too), and an unknown flag gets one line naming it, in the form
"NAME: error: ... (see NAME --help)", and exit code 2."""

from __future__ import annotations

import argparse
import subprocess
import tomllib

import pytest
from conftest import project_binary
from stewart_hil.paths import ROOT, rig_settings, write_rig_variant

TOOLS = [
    "stewart-controller",
    "stewart-plant",
    "stewart-sil",
    "stewart-loop",
    "stewart-model",
    "stewart-can2lcm",
    "stewart-stall",
    "stewart-faultbridge",
    "stewart-busload",
    "stewart-can-codec",
    "stewart-lcm-info",
    "stewart-care",
    "stewart-can-pacer",
]
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(args), capture_output=True, text=True, timeout=30)


@pytest.mark.parametrize("tool", TOOLS)
def test_help_version_and_a_bad_flag(tool):
    exe = str(project_binary(tool))
    r = _run(exe, "--help")
    assert r.returncode == 0 and "Usage:" in r.stdout and "--version" in r.stdout, r.stdout
    r = _run(exe, "--version")
    assert r.returncode == 0 and r.stdout.strip() == f"{tool} {VERSION}", r.stdout
    r = _run(exe, "--no-such-flag")
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"{tool}: error: ") and "--no-such-flag" in lines[0], lines[0]
    assert lines[0].endswith(f"(see {tool} --help)"), lines[0]
    assert "Traceback" not in r.stderr and "terminate called" not in r.stderr


def test_the_fault_bridge_runs_one_priority_above_the_controller(tmp_path):
    from stewart_hil.rig import bridge_fifo_priority

    rig = rig_settings()["resolved"]
    assert bridge_fifo_priority() == rig["controller"]["fifo_priority"] + 1
    plain = write_rig_variant(tmp_path / "plain", {"fifo_priority": "0"})
    assert bridge_fifo_priority(plain) == 0  # a controller without one: the bridge neither
    top = write_rig_variant(tmp_path / "top", {"controller.fifo_priority": "99"})
    assert bridge_fifo_priority(top) == 99
    exe = str(project_binary("stewart-faultbridge"))
    r = _run(exe, "--controller", "vcan0", "--plant", "vcan1", "--fifo-priority", "100")
    assert r.returncode == 2 and "--fifo-priority" in r.stderr, r.stderr


# The tools that read a rig file take --set (docs/config.md); each refuses a bad one by its key.
SET_TOOLS = ["stewart-controller", "stewart-plant", "stewart-sil", "stewart-loop"]


@pytest.mark.parametrize("tool", SET_TOOLS)
def test_every_rig_tool_takes_set_and_the_loader_names_a_bad_one(tool):
    exe = str(project_binary(tool))
    r = _run(exe, "--set", "control.rate_hz=100000", "--can", "vcan0")
    if tool in ("stewart-sil", "stewart-loop"):
        r = _run(exe, "--set", "control.rate_hz=100000")
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "(--set): control.rate_hz = 100000: must be in" in r.stderr, r.stderr
    r = _run(exe, "--set", "rate_hz=5")
    assert r.returncode == 2 and "expected section.key=value" in r.stderr, r.stderr


def test_stewart_hil_version_and_every_subcommand_help():
    import sys

    py = [sys.executable, "-m", "stewart_hil.cli"]
    r = subprocess.run([*py, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"stewart-hil {VERSION}", r.stdout
    from stewart_hil.cli import _parser

    (sub,) = [a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)]
    commands = list(sub.choices)
    # Every one answers --help with a description (its one-line help as a sentence), exit 0.
    assert "run" in commands and "drives" in commands, commands
    for c in commands:
        h = subprocess.run([*py, c, "--help"], capture_output=True, text=True, timeout=60)
        assert h.returncode == 0, (c, h.stderr)
        description = h.stdout.split("\n\n")[1] if "\n\n" in h.stdout else ""
        assert description.strip().endswith("."), (c, h.stdout[:300])
