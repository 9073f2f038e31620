"""Progress of long work (a rig run, a catalog) on the terminal and in logs.

On a terminal a progress line is rewritten in place; otherwise (a CI log, a pipe) it is a plain
line at most every PLAIN_EVERY_S. Inside the test guest every line is forwarded with PREFIX,
and the host's `run_in_vm` shows it the same way (the guest's console cannot rewrite a line).
"""

from __future__ import annotations

import os
import re
import sys
import time
from dataclasses import dataclass, field

PREFIX = "stewart-hil progress: "
ENV = "STEWART_HIL_PROGRESS"  # "forward": every line with PREFIX (set for the guest)
PLAIN_EVERY_S = 10.0  # a plain log gets a line at most this often [s]

_state = {"open": False, "last_plain": 0.0}


def show(text: str, final: bool = False) -> None:
    """Shows one progress line: in place on a terminal, throttled plain lines otherwise."""
    if os.environ.get(ENV) == "forward":
        print(PREFIX + text, flush=True)
        return
    if sys.stdout.isatty():
        sys.stdout.write("\r\x1b[K" + text + ("\n" if final else ""))
        sys.stdout.flush()
        _state["open"] = not final
        return
    now = time.monotonic()
    if final or now - _state["last_plain"] >= PLAIN_EVERY_S:
        _state["last_plain"] = now
        print(text, flush=True)


def end() -> None:
    """Ends an in-place line before other output."""
    if _state["open"]:
        sys.stdout.write("\n")
        sys.stdout.flush()
        _state["open"] = False


_LINE = re.compile(r"progress: cycle (\d+), t ([0-9.]+) s(?: of ([0-9.e+]+) s)?, ([a-z ]+)$")


@dataclass
class RunProgress:
    """Turns the controller's `--progress` lines into done/total, rate and ETA."""

    start: float = field(default_factory=time.monotonic)
    last: tuple[float, int, float] | None = None  # wall [s], cycle, trajectory time [s]

    def line(self, text: str) -> str | None:
        """The display text for one controller stderr line, None if it is not progress."""
        m = _LINE.search(text.strip())
        if not m:
            return None
        cycle, t_s = int(m.group(1)), float(m.group(2))
        total_s = float(m.group(3)) if m.group(3) else 0.0
        state = m.group(4)
        now = time.monotonic()
        rate = eta = ""
        if self.last and now > self.last[0]:
            wall, c0, t0 = self.last
            rate = f", {(cycle - c0) / (now - wall):.1f} cycles/s"
            pace = (t_s - t0) / (now - wall)  # trajectory seconds per wall second
            if total_s > 0 and pace > 0 and state == "running":
                eta = f", ETA {(total_s - t_s) / pace:.0f} s"
        self.last = (now, cycle, t_s)
        done = (
            f"{100.0 * t_s / total_s:3.0f} % (t {t_s:.2f} of {total_s:g} s)"
            if total_s
            else (f"t {t_s:.2f} s")
        )
        return f"rig: {done}, cycle {cycle}{rate}{eta}, {state}, {now - self.start:.0f} s"
