"""`stewart-hil test`: every tier in one command with one summary.

Lint (ruff, clang-format); for each preset (default, then the ASan+UBSan build): ctest and the
unit pytest tests against that build's binaries; then the HIL tier (pytest marker `hil`) of the
default build: natively in a network namespace where the kernel has vcan, else inside the QEMU
guest of `stewart-hil vm`, one boot for the whole tier. Counts come from JUnit XML files.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from stewart_hil.build import BuildError, build_preset
from stewart_hil.commands.common import Adder
from stewart_hil.paths import PRESET_DIRS, RESULTS_DIR, ROOT
from stewart_hil.rig.netns import NetnsError, run_in_netns
from stewart_hil.rig.vcan import kernel_has_can
from stewart_hil.rig.vm import VmError, run_in_vm

CXX_DIRS = ("model", "config", "tools", "tests", "firmware", "plant_sim", "can_protocol")
TIMES = ROOT / ".cache" / "hil" / "test-step-times.json"  # each step's last duration [s]


class Steps:
    """Numbers the steps ("[3 of 10]") and says how long each took and took the last time."""

    def __init__(self, total: int) -> None:
        self.total, self.done = total, 0
        try:
            self.last: dict[str, float] = json.loads(TIMES.read_text())
        except (OSError, ValueError):
            self.last = {}

    def begin(self, step: str, detail: str = "") -> float:
        self.done += 1
        before = self.last.get(step)
        was = f" (last run: {before:.0f} s)" if before is not None else ""
        tail = f": {detail}" if detail else ""
        print(f"\n=== [{self.done} of {self.total}] {step}{tail}{was}", flush=True)
        return time.monotonic()

    def end(self, step: str, start: float) -> None:
        took = time.monotonic() - start
        print(f"--- {step}: {took:.0f} s", flush=True)
        self.last[step] = took
        try:
            TIMES.parent.mkdir(parents=True, exist_ok=True)
            TIMES.write_text(json.dumps(self.last, indent=1) + "\n")
        except OSError:
            pass  # the times are a courtesy; a read-only checkout still tests


_steps = Steps(0)


@dataclass
class Tally:
    """Test counts of one run, and the steps that failed."""

    passed: int = 0
    failed: int = 0
    skipped: int = 0
    failures: list[str] = field(default_factory=list)

    def fail(self, step: str) -> None:
        self.failures.append(step)


def _junit_counts(path: Path) -> tuple[int, int, int]:
    """(passed, failed, skipped) from a JUnit XML file of pytest or ctest."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    tests = failed = skipped = 0
    for s in suites:
        tests += int(s.get("tests", 0))
        failed += int(s.get("failures", 0)) + int(s.get("errors", 0))
        skipped += int(s.get("skipped", s.get("disabled", 0)))
    return tests - failed - skipped, failed, skipped


def _add_counts(tally: Tally, xml: Path) -> int:
    """Adds a JUnit report's counts to the tally; returns how many tests ran (passed + failed)."""
    p, f, s = _junit_counts(xml)
    tally.passed, tally.failed, tally.skipped = (
        tally.passed + p,
        tally.failed + f,
        tally.skipped + s,
    )
    return p + f


def _run(step: str, cmd: list[str], tally: Tally, env: dict[str, str] | None = None) -> int:
    shown = " ".join(cmd) if len(cmd) < 12 else " ".join([*cmd[:8], f"... ({len(cmd)} args)"])
    start = _steps.begin(step, shown)
    rc = subprocess.run(cmd, cwd=ROOT, env=env, check=False).returncode
    _steps.end(step, start)
    if rc != 0:
        tally.fail(f"{step} (exit {rc})")
    return rc


def _lint(tally: Tally, python: str) -> None:
    _run("ruff check", [python, "-m", "ruff", "check", "."], tally)
    _run("ruff format", [python, "-m", "ruff", "format", "--check", "."], tally)
    files = sorted(
        str(p.relative_to(ROOT))
        for d in CXX_DIRS
        if (ROOT / d).is_dir()
        for p in (ROOT / d).rglob("*")
        if p.suffix in {".cpp", ".hpp", ".h", ".cc"}
    )
    _run("clang-format", ["clang-format", "--dry-run", "--Werror", *files], tally)


def _tier(preset: str, tally: Tally, python: str, pytest_args: list[str]) -> None:
    build_dir = ROOT / PRESET_DIRS[preset]
    start = _steps.begin(f"build [{preset}]", "cmake configure and build, every target")
    try:
        build_preset(preset)
    except BuildError as e:
        print(f"=== build {preset}: FAILED\n{e}", flush=True)
        tally.fail(f"build {preset}")
        return
    finally:
        _steps.end(f"build [{preset}]", start)
    reports = RESULTS_DIR / "test-reports" / preset
    reports.mkdir(parents=True, exist_ok=True)
    ctest_xml = reports / "ctest.xml"
    ctest_xml.unlink(missing_ok=True)
    _run(
        f"ctest [{preset}]",
        # One test per core: ctest's tests are independent processes, and the timed ones (the
        # wall clock's) assert what their own measured times imply, not an absolute bound.
        ["ctest", "--preset", preset, "--parallel", str(os.cpu_count() or 1)]
        + ["--output-junit", str(ctest_xml), "--timeout", "300"],
        tally,
    )
    if ctest_xml.is_file():
        if _add_counts(tally, ctest_xml) == 0:
            tally.fail(f"ctest [{preset}] ran no test")
    else:
        tally.fail(f"ctest [{preset}] wrote no report")

    env = dict(os.environ)
    env["STEWART_HIL_BIN"] = str(build_dir / "bin")
    env["STEWART_HIL_PRESET"] = preset
    # One pytest-xdist worker per core: the unit tier's tests are independent (each in its own
    # tmp_path) and most of their time is one single-threaded stewart-sil or pip at a time. On
    # this 2-core machine: 89 s instead of 170 s (docs/benchmarks.md).
    args = ["-m", "not hil", "-n", "auto", *pytest_args]
    run_pytest(f"pytest [{preset}]", reports / "pytest.xml", tally, python, args, env)


def _hil_files(python: str, pytest_args: list[str]) -> list[str]:
    """The test files that hold `hil` tests, collected here on the host, so that the guest
    imports only those: a test module's imports cost the TCG guest about 100x what they cost
    natively, and collecting all of tests/python there took about a minute. Empty (the guest
    collects as usual) when the caller passed pytest arguments of their own or collecting here
    fails; the guest's own collection then reports what is wrong."""
    if pytest_args:
        return []
    cmd = [python, "-m", "pytest", "--collect-only", "-q", "-m", "hil", "-p", "no:cacheprovider"]
    try:
        out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired):
        return []
    if out.returncode != 0:
        return []
    files = {line.split("::", 1)[0] for line in out.stdout.splitlines() if "::" in line}
    return [str(ROOT / f) for f in sorted(files)]


def _hil_tier(preset: str, tally: Tally, python: str, pytest_args: list[str]) -> None:
    """The `hil` tests in one isolated environment: a namespace natively, else the guest."""
    reports = RESULTS_DIR / "test-reports" / preset
    reports.mkdir(parents=True, exist_ok=True)
    xml = reports / "hil.xml"
    xml.unlink(missing_ok=True)
    env = [
        "env",
        f"STEWART_HIL_BIN={ROOT / PRESET_DIRS[preset] / 'bin'}",
        f"STEWART_HIL_PRESET={preset}",
        "PYTHONDONTWRITEBYTECODE=1",
    ]
    pytest_cmd = [python, "-m", "pytest", "-m", "hil", "-p", "no:cacheprovider"]
    pytest_cmd += [f"--junitxml={xml}", *pytest_args, *_hil_files(python, pytest_args)]
    native = kernel_has_can()
    where = "network namespace (native vcan)" if native else "QEMU guest (no CAN in this kernel)"
    step = f"pytest hil [{preset}] in a {where}"
    start = _steps.begin(f"pytest hil [{preset}]", where)
    try:
        if native:
            rc = run_in_netns([*env, *pytest_cmd])
        else:
            rc = run_in_vm([*env, *pytest_cmd], rwdirs=[RESULTS_DIR])
    except (VmError, NetnsError) as e:
        print(f"stewart-hil test: HIL tier could not run: {e}", flush=True)
        tally.fail(f"{step}: {e}")
        return
    finally:
        _steps.end(f"pytest hil [{preset}]", start)
    if rc != 0:
        tally.fail(f"{step} (exit {rc}{', no tests collected' if rc == 5 else ''})")
    if xml.is_file():
        if _add_counts(tally, xml) == 0:
            tally.fail(f"{step} ran no test")
    else:
        tally.fail(f"{step} wrote no report")


def run_pytest(
    step: str,
    xml: Path,
    tally: Tally,
    python: str,
    pytest_args: list[str],
    env: dict[str, str] | None = None,
) -> None:
    """Runs pytest as one step; exit code 5 (no tests collected) is a failure, not a pass."""
    xml.unlink(missing_ok=True)
    rc = _run(step, [python, "-m", "pytest", f"--junitxml={xml}", *pytest_args], tally, env)
    if rc == 5:
        tally.fail(f"{step} collected no tests")
    if xml.is_file():
        _add_counts(tally, xml)


def run_tests(presets: list[str], lint: bool, pytest_args: list[str], hil: bool = True) -> int:
    """Runs the tiers; prints one summary; returns the process exit code (0 only if all passed)."""
    global _steps
    python = sys.executable
    tally = Tally()
    # lint: 3 steps; per preset: build, ctest, pytest; the HIL tier: 1.
    _steps = Steps(3 * lint + 3 * len(presets) + hil)
    if lint:
        _lint(tally, python)
    for preset in presets:
        _tier(preset, tally, python, pytest_args)
    if hil:
        _hil_tier(presets[0], tally, python, pytest_args)
    print("\n=== stewart-hil test summary")
    hil_on = presets[0] if hil else "off"
    print(f"presets: {', '.join(presets)}; lint: {'on' if lint else 'off'}; hil: {hil_on}")
    for step in tally.failures:
        print(f"FAILED step: {step}")
    if tally.skipped and os.environ.get("CI") == "true":
        # In CI every test must run: a skip would hide a missing capability.
        tally.fail(f"{tally.skipped} test(s) skipped in CI")
    skipped = f", {tally.skipped} skipped" if tally.skipped else ""
    print(f"summary: {tally.passed} passed, {tally.failed} failed{skipped}")
    return 1 if tally.failures or tally.failed else 0


def register(add: Adder) -> argparse.ArgumentParser:
    """The subcommand's parser, its options and defaults."""
    p = add("test", help="every test tier with one summary")
    p.add_argument("--quick", action="store_true", help="default preset only, no ASan build")
    p.add_argument("--preset", action="append", help="run only this preset (repeatable)")
    p.add_argument("--no-lint", action="store_true", help="skip ruff and clang-format")
    p.add_argument("--no-hil", action="store_true", help="skip the HIL tier (never in CI)")
    p.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Runs `stewart-hil test`; the exit code."""
    presets = args.preset or (["default"] if args.quick else ["default", "asan"])
    if args.no_hil and os.environ.get("CI") == "true":
        print("stewart-hil: error: --no-hil is refused in CI", file=sys.stderr)
        return 2
    return run_tests(
        presets, lint=not args.no_lint, pytest_args=args.pytest_args, hil=not args.no_hil
    )
