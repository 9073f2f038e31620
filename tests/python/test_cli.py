"""Every C++ tool's command line (CLI11 through stewart::cli, can_protocol/cli): --help prints the
usage and exits 0, --version prints "NAME VERSION" (the project's version, CMake's project(),
which the Python package's __version__ and its installed metadata carry too), and an unknown
flag gets one line naming it, in the form "NAME: error: ... (see NAME --help)", and exit code 2."""

from __future__ import annotations

import argparse
import re
import subprocess

import pytest
from conftest import project_binary, project_version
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
VERSION = project_version()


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
    from stewart_hil.rig.processes import bridge_fifo_priority

    rig = rig_settings()["resolved"]
    assert bridge_fifo_priority() == rig["controller"]["fifo_priority"] + 1
    plain = write_rig_variant(tmp_path / "plain", {"fifo_priority": "0"})
    assert bridge_fifo_priority(plain) == 0  # a controller without one: the bridge neither
    top = write_rig_variant(tmp_path / "top", {"controller.fifo_priority": "99"})
    assert bridge_fifo_priority(top) == 99
    exe = str(project_binary("stewart-faultbridge"))
    r = _run(exe, "--controller-can", "vcan0", "--plant-can", "vcan1", "--fifo-priority", "100")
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
    # pyproject.toml's dynamic version: what pip installed is the same version.
    from importlib.metadata import version

    assert version("stewart-hil") == VERSION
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


# --- One command-line grammar (docs/architecture.md "One command-line grammar") ---------------

# Spellings the grammar retired; no tool may take them again.
RETIRED = ["--iface", "--minutes", "--controller", "--plant", "--rig", "--rules", "--mode"]
# Programs whose subcommands are one tool to the grammar (their flags are folded together).
FOLDED = {"stewart-model", "stewart-can-codec"}
HELP_COLUMN = 28  # CLI11's column_width in stewart::cli::conventions


def _cli11_flags(text: str) -> dict[str, tuple[str, str | None]]:
    """{--flag: (help text, default)} from a CLI11 help screen: an option line is
    '  --flag TYPE[=DEFAULT]  help', its help continued on lines indented past the flag."""
    flags: dict[str, tuple[str, str | None]] = {}
    current = None
    for line in text.splitlines():
        m = re.match(r"^  (?:-\w,)?(--[\w-]+)", line)
        if m:
            # The help starts at column HELP_COLUMN (stewart::cli::conventions), or on the next
            # line when the flag and its spec reach it.
            fits = len(line) > HELP_COLUMN and line[HELP_COLUMN - 1] == " "
            head, text = (line[:HELP_COLUMN], line[HELP_COLUMN:]) if fits else (line, "")
            flags[m.group(1)] = (text.strip(), _cli11_default(head[m.end() :].strip()))
            current = m.group(1)
        elif current and line.startswith(" " * 8) and line.strip():
            text = (flags[current][0] + " " + line.strip()).strip()
            flags[current] = (text, flags[current][1])
        else:
            current = None
    return flags


def _cli11_default(spec: str) -> str | None:
    """The default in a CLI11 option spec (TYPE[:VALIDATOR][=DEFAULT][ REQUIRED][ ...]), e.g.
    'FLOAT:>=0=2' -> '2', 'INT:INT in [1 - 1024]=64' -> '64', 'FLOAT:>=0' -> None."""
    spec = spec.removesuffix(" ...").removesuffix(" REQUIRED")
    rest = spec[len("KEY=VALUE") :] if spec.startswith("KEY=VALUE") else spec
    m = re.search(r"(?<![<>])=([^=]*)$", rest)
    return m.group(1) if m else None


def _python_flags(parser: argparse.ArgumentParser) -> dict[str, dict]:
    """{'stewart-hil CMD [SUB]': {--flag: (help, default)}} for every (nested) subcommand."""
    out: dict[str, dict] = {}

    def walk(p: argparse.ArgumentParser, name: str) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        flags = {}
        for a in p._actions:
            for opt in a.option_strings:
                if opt.startswith("--"):
                    d = a.default
                    flags[opt] = (a.help or "", None if d is None or d is False else str(d))
        if name != "stewart-hil":
            out[name] = flags
        for s in subs:
            for cmd, sp in s.choices.items():
                walk(sp, f"{name} {cmd}")

    walk(parser, "stewart-hil")
    return out


def _all_flags() -> dict[str, dict]:
    """Every tool's flags: the C++ tools' from --help (subcommands of FOLDED programs folded),
    stewart-hil's subcommands' from its parser."""
    from stewart_hil.cli import _parser

    tools: dict[str, dict] = {}
    for tool in TOOLS:
        exe = str(project_binary(tool))
        flags = _cli11_flags(_run(exe, "--help").stdout)
        if tool in FOLDED:
            top = _run(exe, "--help").stdout
            for cmd in re.findall(r"^  ([a-z]+)\s{2,}", top.split("Subcommands:")[-1], re.M):
                for k, v in _cli11_flags(_run(exe, cmd, "--help").stdout).items():
                    flags.setdefault(k, v)
        tools[tool] = flags
    tools.update(_python_flags(_parser()))
    for flags in tools.values():
        flags.pop("--help", None)
        flags.pop("--version", None)
    return tools


def _grammar_table() -> list[dict]:
    """The rows of docs/architecture.md's grammar table: flag, phrase, default, tools."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## One command-line grammar", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        if len(cells) != 4 or not cells[0].startswith("`--"):
            continue
        phrase = re.findall(r"“([^”]+)”", cells[1])
        assert len(phrase) == 1, f"grammar row {cells[0]}: one “phrase” its help says"
        tools = [t.strip(" `") for t in cells[3].split(",")]
        for flag in re.findall(r"`(--[\w-]+)", cells[0]):
            rows.append({"flag": flag, "phrase": phrase[0], "default": cells[2], "tools": tools})
    assert rows, "docs/architecture.md has no grammar table"
    return rows


def _same_default(shown: str | None, expected: str) -> bool:
    if shown is None:
        return False
    try:
        return float(shown) == float(expected)
    except ValueError:
        return shown == expected or shown.endswith("/" + expected)


def test_the_flags_tools_share_follow_one_grammar():
    """Each flag two tools share is a row of the table, taken by exactly the tools it lists, with
    the meaning its phrase says (in every tool's help) and, where the row gives one, the same
    default; the retired spellings are gone."""
    tools = _all_flags()
    rows = _grammar_table()
    in_table = {r["flag"] for r in rows}
    for r in rows:
        having = sorted(t for t, flags in tools.items() if r["flag"] in flags)
        assert having == sorted(r["tools"]), (r["flag"], "table", r["tools"], "tools", having)
        helps = {t: tools[t][r["flag"]][0].replace("%%", "%") for t in having}
        defaults = {t: tools[t][r["flag"]][1] for t in having}
        if r["phrase"] == "same help":  # a wrapper's flags: the wrapped tool's words, defaults
            assert len(set(helps.values())) == 1, (r["flag"], helps)
            first = next(iter(defaults.values()))
            assert all(d == first or _same_default(d, first or "") for d in defaults.values()), (
                r["flag"],
                defaults,
            )
            continue
        for t in having:
            help_text, default = helps[t], defaults[t]
            assert r["phrase"].lower() in help_text.lower(), (t, r["flag"], help_text)
            want = r["default"].strip("`")
            if want in ("none", "off", "none: required"):
                assert default is None, (t, r["flag"], default)
            elif want != "per tool":
                said = f"default: {want}" in help_text
                assert said or _same_default(default, want), (t, r["flag"], default, help_text)
    shared: dict[str, list[str]] = {}
    for t, flags in tools.items():
        for f in flags:
            shared.setdefault(f, []).append(t)
    unlisted = {f: ts for f, ts in shared.items() if len(ts) > 1 and f not in in_table}
    assert not unlisted, f"flags shared but not in the grammar table: {unlisted}"
    for t, flags in tools.items():
        assert not set(RETIRED) & set(flags), (t, set(RETIRED) & set(flags))
