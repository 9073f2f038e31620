"""The fault catalog: every case with its bounds (CASES), and one case by its number."""

from __future__ import annotations

from .bounds import CIRCLE_SPEED_M_S, OPEN_LOOP, UNBOUNDED, stop_bound_um
from .case import Case
from .cases_drive import drive_cases
from .cases_wire import wire_cases


def _with_bounds(cases: list[Case]) -> list[Case]:
    """Gives each case that ends in a stop its excursion bound (or the reason it has none); an
    open-loop stop gets its time here and its X from the run (_measure)."""
    for c in cases:
        e = c.expect
        if c.number in UNBOUNDED:
            e.excursion_why = UNBOUNDED[c.number]
        elif c.number in OPEN_LOOP:
            seconds, e.open_loop_counted = OPEN_LOOP[c.number]
            e.open_loop_s = seconds(c)
        elif e.cause and not c.refusals:
            speed = CIRCLE_SPEED_M_S if c.trajectory == "circle" else 0.0
            e.excursion_um, e.excursion_why = stop_bound_um(speed)
    return cases


CASES = _with_bounds(wire_cases() + drive_cases())


def case(number: str) -> Case:
    for c in CASES:
        if c.number == number:
            return c
    raise KeyError(f"no fault case {number!r} (cases: {', '.join(c.number for c in CASES)})")
