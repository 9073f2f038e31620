"""The one base of the package's errors: what `stewart-hil` reports as a single line
"stewart-hil: error: MESSAGE" with exit code 2 (bad input, a missing part, a refused run)."""

from __future__ import annotations


class HilError(RuntimeError):
    """An error whose message names what failed, where and why; the CLI prints it as one line."""
