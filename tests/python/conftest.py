"""Shared fixtures of the Python tests: the binaries of the build under test ($STEWART_HIL_BIN)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from stewart_hil.paths import CONFIG_DIR, ROOT, MissingBinaryError, binary, restore_stop_signals

pytest_plugins = ("hil_fixtures",)
# pytest started from a background job: the processes the tests start must stop on SIGINT.
restore_stop_signals()


def pytest_runtest_setup(item: pytest.Item) -> None:
    """A HIL test outside the HIL environment fails with the reason; it is never skipped."""
    if item.get_closest_marker("hil") is not None:
        from hil_fixtures import require_hil_env

        require_hil_env()


@pytest.fixture(scope="session")
def model_bin() -> Path:
    """stewart-model of the build under test. Missing means the build is broken: fail, not skip."""
    return project_binary("stewart-model")


def project_binary(name: str) -> Path:
    """A project executable of the build under test ($STEWART_HIL_BIN), or a failed test."""
    try:
        return binary(name)
    except MissingBinaryError as e:
        pytest.fail(str(e))


def project_version() -> str:
    """The project's version as CMake's project(VERSION) gives it to every C++ tool."""
    text = (ROOT / "CMakeLists.txt").read_text()
    match = re.search(r"^project\(stewart_hil VERSION (\S+)", text, re.MULTILINE)
    assert match, "CMakeLists.txt: no project(stewart_hil VERSION ...)"
    return match.group(1)


@pytest.fixture()
def run_model(model_bin: Path):
    """Runs stewart-model with arguments; returns the CompletedProcess (never raises on exit)."""

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(model_bin), *args], capture_output=True, text=True, timeout=120, check=False
        )

    return run


@pytest.fixture(scope="session")
def paper_toml() -> Path:
    return CONFIG_DIR / "paper.toml"
