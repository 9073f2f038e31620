"""The Python package's rooms (docs/architecture.md, "The Python half"): one concern per module
and none over 600 lines, commands/ above the rooms and never imported by them, and every error
class of the package a HilError (the CLI prints each as one line, exit code 2)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import stewart_hil
from stewart_hil.errors import HilError

PACKAGE = Path(stewart_hil.__file__).parent
MAX_LINES = 600


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "data" not in p.parts)


def test_no_module_is_over_600_lines():
    long = {
        str(p.relative_to(PACKAGE)): n
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not long, long


def test_the_rooms_never_import_the_commands():
    for p in _modules():
        rel = p.relative_to(PACKAGE)
        if rel.parts[0] == "commands" or rel.name == "cli.py":
            continue
        text = p.read_text()
        assert not re.search(r"^\s*from stewart_hil(\.commands| import commands)", text, re.M), rel


def test_every_error_class_is_a_hil_error():
    errors = []
    for m in pkgutil.walk_packages(stewart_hil.__path__, "stewart_hil."):
        module = importlib.import_module(m.name)
        for name, obj in inspect.getmembers(module, inspect.isclass):
            if obj.__module__ == m.name and issubclass(obj, Exception):
                errors.append(obj)
                assert issubclass(obj, HilError), f"{m.name}.{name} is not a HilError"
    assert len(errors) >= 10, errors
