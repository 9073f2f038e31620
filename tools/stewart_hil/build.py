"""Configure and build a CMake preset, for the presets that ./hil itself did not build."""

from __future__ import annotations

import os
import subprocess

from stewart_hil.errors import HilError
from stewart_hil.paths import PRESET_DIRS, ROOT


class BuildError(HilError):
    """CMake configure or build failed for a preset."""


def build_preset(preset: str) -> None:
    """Configures (with STEWART_WERROR from CI=true) and builds `preset`; raises BuildError."""
    if preset not in PRESET_DIRS:
        raise BuildError(f"unknown preset '{preset}' (expected one of {', '.join(PRESET_DIRS)})")
    werror = "ON" if os.environ.get("CI") == "true" else "OFF"
    steps = [
        ["cmake", "--preset", preset, f"-DSTEWART_WERROR={werror}"],
        ["cmake", "--build", "--preset", preset],
    ]
    for cmd in steps:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-30:])
            raise BuildError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n{tail}")
