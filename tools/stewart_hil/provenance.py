"""Where a run came from: the package's version, the checkout's commit, and the command, as
recorded in each run folder's summary.json (`provenance`)."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys

from stewart_hil import __version__
from stewart_hil.paths import ROOT


def version() -> str:
    """The package's version (stewart_hil.__version__, which pyproject.toml reads)."""
    return __version__


# The host's commit(), passed into the test guest (rig/vm.py): there the checkout is the host's,
# read-only, and `git status` over its 9p file system took about 5 s a call.
COMMIT_ENV = "STEWART_HIL_COMMIT"


def commit() -> str | None:
    """The checkout's commit (12 hex digits, '-dirty' with uncommitted changes to tracked
    files), or None outside a git checkout (an installed package)."""
    if os.environ.get(COMMIT_ENV):
        return os.environ[COMMIT_ENV]
    try:
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def command(argv: list[str] | None = None) -> str:
    """The stewart-hil command line this process runs (sys.argv's arguments)."""
    return shlex.join(["stewart-hil", *(sys.argv[1:] if argv is None else argv)])


def provenance(argv: list[str] | None = None) -> dict:
    """{"version", "commit", "command"} of this process."""
    return {"version": version(), "commit": commit(), "command": command(argv)}
