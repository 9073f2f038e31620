"""The bad-configuration catalog: broken rig, model parameter and scenario files, each refused
before anything runs with one line that names the file, the line, the key and the reason, and
exit code 2 (docs/config.md, "Refused files"). Each case edits one line of a shipped file."""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from stewart_hil.paths import CONFIG_DIR, binary

RIG = (CONFIG_DIR / "rig.toml").read_text()
PAPER = (CONFIG_DIR / "paper.toml").read_text()


@dataclass(frozen=True)
class Case:
    name: str
    kind: str  # "rig", "params" or "scenario"
    edit: tuple[str, str] | None  # regex (one line, MULTILINE) -> replacement; None: text as is
    expect: tuple[str, ...]  # substrings of the error line besides the file name
    text: str | None = None  # a scenario's whole text
    line: bool = True  # the message names a line


CASES = [
    # rig file: missing, wrong type, out of range, inconsistent, unknown
    Case(
        "missing key", "rig", (r"^rate_hz = .*\n", ""), ("control.rate_hz", "missing"), line=False
    ),
    Case(
        "reference witness missing",
        "rig",
        (r"^stale_reference_motion_m = .*\n", ""),
        ("supervisor.stale_reference_motion_m", "missing"),
        line=False,
    ),
    Case(
        "unknown key (typo)", "rig", (r"^rate_hz = ", "rate_hz = 500.0\nrate_Hz = "), ("rate_Hz",)
    ),
    Case("wrong type", "rig", (r"^rate_hz = [^\n#]*", 'rate_hz = "fast" '), ("control.rate_hz",)),
    Case(
        "rate out of range",
        "rig",
        (r"^rate_hz = [^\n#]*", "rate_hz = 20000.0 "),
        ("control.rate_hz", "(0, 10000]"),
    ),
    Case(
        "negative resolution",
        "rig",
        (r"^encoder_resolution_m = [^\n#]*", "encoder_resolution_m = -1e-7 "),
        ("drive.encoder_resolution_m", "(0, 1e-3]"),
    ),
    Case(
        "rated force of zero",
        "rig",
        (r"^rated_force_N = [^\n#]*", "rated_force_N = 0.0 "),
        ("drive.rated_force_N", "must be > 0"),
    ),
    Case(
        "max force per-mille of 0",
        "rig",
        (r"^max_force_per_mille = [^\n#]*", "max_force_per_mille = 0 "),
        ("drive.max_force_per_mille",),
    ),
    Case(
        "quick stop deceleration of 0",
        "rig",
        (r"^quick_stop_deceleration_m_per_s2 = [^\n#]*", "quick_stop_deceleration_m_per_s2 = 0.0 "),
        ("drive.quick_stop_deceleration_m_per_s2", "0x6085"),
    ),
    Case(
        "leg speed limit of 0",
        "rig",
        (r"^max_speed_m_per_s = [^\n#]*", "max_speed_m_per_s = 0.0 "),
        ("drive.max_speed_m_per_s", "must be > 0"),
    ),
    Case(
        "five legs",
        "rig",
        (r"^zero_length_m = [^\n#]*", "zero_length_m = [0.35, 0.35, 0.35, 0.35, 0.35] "),
        ("legs.zero_length_m", "6"),
    ),
    Case(
        "inconsistent leg limits",
        "rig",
        (r"^min_length_m = [^\n#]*", "min_length_m = [0.9, 0.36, 0.36, 0.36, 0.36, 0.36] "),
        ("legs.",),
    ),
    Case(
        "home outside the stroke",
        "rig",
        (r"^max_length_m = [^\n#]*", "max_length_m = [0.5, 0.84, 0.84, 0.84, 0.84, 0.84] "),
        ("legs.", "home"),
    ),
    Case(
        "unknown bus kind",
        "rig",
        (r'^kind = "classic"[^\n#]*', 'kind = "flexray" '),
        ("bus.kind", "classic"),
    ),
    Case(
        "FD data bitrate on classic CAN",
        "rig",
        (r"^data_bitrate_bps = [^\n#]*", "data_bitrate_bps = 2000000 "),
        ("bus.data_bitrate_bps",),
    ),
    Case(
        "budget ceiling over 100 %",
        "rig",
        (r"^budget_ceiling_percent = [^\n#]*", "budget_ceiling_percent = 150.0 "),
        ("bus.budget_ceiling_percent", "(0, 100]"),
    ),
    Case(
        "unknown outer loop",
        "rig",
        (r'^outer_loop = "lqr"[^\n#]*', 'outer_loop = "mpc" '),
        ("control.outer_loop",),
    ),
    Case(
        "observer too fast for the rate",
        "rig",
        (r"^observer_omega_rad_s = [^\n#]*", "observer_omega_rad_s = 5000.0 "),
        ("control.observer_omega_rad_s",),
    ),
    Case(
        "substep longer than a period",
        "rig",
        (r"^substep_s = [^\n#]*", "substep_s = 0.01 "),
        ("plant.substep_s", "1/control.rate_hz"),
    ),
    Case(
        "negative brake force",
        "rig",
        (r"^brake_holding_force_N = [^\n#]*", "brake_holding_force_N = -1.0 "),
        ("brake_holding_force_N", ">= 0"),
    ),
    Case(
        "rest pads above home",
        "rig",
        (r"^rest_pad_z_m = [^\n#]*", "rest_pad_z_m = 0.5 "),
        ("plant.rest_pad_z_m", "above the rest pads"),
    ),
    Case(
        "unknown safe reaction",
        "rig",
        (r'^reaction = "quick_stop"[^\n#]*', 'reaction = "pray" '),
        ("supervisor.reaction",),
    ),
    Case(
        "master heartbeat slower than the drives' consumer",
        "rig",
        (r"^master_heartbeat_ms = [^\n#]*", "master_heartbeat_ms = 500 "),
        ("controller.master_heartbeat_ms",),
    ),
    Case(
        "stop slowdown of 0",
        "rig",
        (r"^stop_slowdown_s = [^\n#]*", "stop_slowdown_s = 0.0 "),
        ("controller.stop_slowdown_s",),
    ),
    Case(
        "drives' limits beyond the end stops",
        "rig",
        (r"^drive_limit_margin_m = [^\n#]*", "drive_limit_margin_m = 0.02 "),
        ("legs.drive_limit_margin_m", "inside the mechanical stroke"),
    ),
    Case(
        "way back faster than the actuator",
        "rig",
        (r"^return_speed_m_per_s = [^\n#]*", "return_speed_m_per_s = 0.8 "),
        ("controller.return_speed_m_per_s", "drive.max_speed_m_per_s"),
    ),
    Case(
        "missing parameter file",
        "rig",
        (r'^nominal = "paper.toml"', 'nominal = "absent.toml"'),
        ("absent.toml",),
        line=False,
    ),
    Case(
        "TOML syntax error",
        "rig",
        (r"^rate_hz = [^\n#]*", "rate_hz = = 500 "),
        ("syntax", "column"),
    ),
    # model parameter file
    Case(
        "negative mass",
        "params",
        (r"^mass_kg = 40.0", "mass_kg = -40.0"),
        ("platform.mass_kg = -40", "must be"),
    ),
    Case(
        "inertia not positive definite",
        "params",
        (r"\[1\.02, 0\.02, 0\.0\]", "[-1.02, 0.02, 0.0]"),
        ("platform.inertia_kg_m2",),
    ),
    # scenario file
    Case(
        "event before t = 0",
        "scenario",
        None,
        ("event[0].at_s", ">= 0"),
        text='[[event]]\nat_s = -1\nkind = "wrench"\nwrench = [0, 0, 1, 0, 0, 0]\n',
    ),
    Case(
        "unknown event kind",
        "scenario",
        None,
        ("event[0].kind",),
        text='[[event]]\nat_s = 1\nkind = "earthquake"\n',
    ),
    Case(
        "event on node 7",
        "scenario",
        None,
        ("event[0].node",),
        text='[[event]]\nat_s = 1\nkind = "drop_tpdo"\nnode = 7\nduration_s = 0.1\n',
    ),
    Case(
        "payload with a duration",
        "scenario",
        None,
        ("event[0].duration_s",),
        text='[[event]]\nat_s = 1\nkind = "payload"\nmass_kg = 2.0\n'
        "offset_m = [0, 0, 0]\nduration_s = 1\n",
    ),
    Case(
        "encoder jump of zero",
        "scenario",
        None,
        ("event[0].jump_m", "non-zero"),
        text='[[event]]\nat_s = 1\nkind = "encoder_jump"\nnode = 2\njump_m = 0.0\n',
    ),
]


def _write(case: Case, tmp: Path) -> tuple[Path, list[str]]:
    """The broken file in `tmp` (with the parameter file next to a rig) and the command."""
    shutil.copy(CONFIG_DIR / "paper.toml", tmp / "paper.toml")
    if case.kind == "scenario":
        path = tmp / "scenario.toml"
        path.write_text(case.text or "")
        return path, [str(binary("stewart-sil")), "--scenario", str(path), "--duration", "0.01"]
    base = RIG if case.kind == "rig" else PAPER
    assert case.edit is not None
    pattern, repl = case.edit
    text, n = re.subn(pattern, repl, base, count=1, flags=re.MULTILINE)
    assert n == 1, f"{case.name}: the edit {pattern!r} does not match the shipped file"
    path = tmp / ("rig.toml" if case.kind == "rig" else "params.toml")
    path.write_text(text)
    if case.kind == "rig":
        return path, [str(binary("stewart-model")), "rig", "--config", str(path)]
    return path, [str(binary("stewart-model")), "--params", str(path), "params"]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_broken_file_is_refused_with_file_line_key_and_reason(case: Case, tmp_path: Path) -> None:
    path, cmd = _write(case, tmp_path)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2, f"{case.name}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, f"one line, not a traceback or a dump: {r.stderr!r}"
    msg = lines[0]
    assert ": error: " in msg
    assert str(path) in msg or any(e.endswith(".toml") and e in msg for e in case.expect), msg
    if case.line:
        assert re.search(re.escape(str(path)) + r":\d+", msg), f"no line number: {msg}"
    for e in case.expect:
        assert e in msg, f"{case.name}: {e!r} not in {msg!r}"


def test_the_catalog_has_at_least_25_cases() -> None:
    assert len(CASES) >= 25


def test_a_directory_instead_of_a_file_is_refused(tmp_path: Path) -> None:
    r = subprocess.run(
        [str(binary("stewart-model")), "rig", "--config", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert str(tmp_path) in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.hil
def test_an_interface_that_does_not_exist_is_refused(tmp_path: Path) -> None:
    # A HIL test: it opens a CAN socket, so it runs only inside the guest or namespace the HIL
    # tier prepares (there is no vcan9 there), never on the host's interfaces.
    path = tmp_path / "rig.toml"
    path.write_text(RIG.replace('interface = "vcan0"', 'interface = "vcan9"'))
    shutil.copy(CONFIG_DIR / "paper.toml", tmp_path / "paper.toml")
    r = subprocess.run(
        [str(binary("stewart-plant")), "--config", str(path), "--wall-limit", "1"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2, r.stderr
    assert "vcan9" in r.stderr and len(r.stderr.strip().splitlines()) == 1
