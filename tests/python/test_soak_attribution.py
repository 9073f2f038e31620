"""How the soak explains a missing-TPDO reaction by the plant's own lateness (soak._plant_late_ms,
docs/soak.md): each of the reaction's faulty cycles must have had the plant answer
its SYNC after the TPDO deadline. Synthetic cycles of 20 ms with a 12.75 ms deadline (GUEST_RT's),
as the controller's CSV and the plant's truth messages give them."""

from __future__ import annotations

import pytest
from stewart_hil.experiments.soak import _plant_late_ms

T = 0.020  # s
DEADLINE = 0.01275  # s


def _rows(n: int) -> list[dict]:
    return [{"sync_ns": str(round((1.0 + k * T) * 1e9))} for k in range(n)]


def _truths(answer_after_s: list[float]) -> list[tuple[float, float]]:
    """One truth per SYNC k: published answer_after_s[k] after it, its SYNC arriving 50 us after
    the send."""
    return [(1.0 + k * T + d, 1.0 + k * T + 50e-6) for k, d in enumerate(answer_after_s)]


def test_three_late_answers_in_a_row_explain_the_three_missing_cycles():
    rows = _rows(6)
    truths = _truths([0.003, 0.003, 0.0185, 0.0182, 0.0236, 0.003])
    assert _plant_late_ms(rows[2:5], truths, DEADLINE) == pytest.approx([18.5, 18.2, 23.6])


def test_one_answer_in_time_explains_nothing():
    rows = _rows(6)
    truths = _truths([0.003, 0.003, 0.0185, 0.005, 0.0236, 0.003])
    assert _plant_late_ms(rows[2:5], truths, DEADLINE) == []


def test_a_late_answer_to_the_sync_before_is_not_taken_for_this_one():
    # SYNC 2 answered 21.2 ms late: 1.2 ms after SYNC 3 was sent. The first truth after SYNC 3
    # is that one, but it answers SYNC 2: SYNC 3's own answer (23.6 ms) is what counts.
    rows = _rows(5)
    truths = _truths([0.003, 0.003, 0.0212, 0.0236, 0.003])
    assert _plant_late_ms(rows[3:4], truths, DEADLINE) == pytest.approx([23.6])
    # And the other way: SYNC 3 answered in time, after SYNC 2's late answer came in its window.
    truths = _truths([0.003, 0.003, 0.0212, 0.004, 0.003])
    assert _plant_late_ms(rows[3:4], truths, DEADLINE) == []


def test_two_syncs_answered_in_one_message_count_for_both():
    # The plant read SYNCs 2 and 3 together, 25 ms after SYNC 2 (5 ms after SYNC 3), and
    # published once: SYNC 2 late, SYNC 3 in time.
    rows = _rows(5)
    truths = [t for k, t in enumerate(_truths([0.003, 0.003, 0.0, 0.0, 0.003])) if k != 2]
    truths[2] = (1.0 + 2 * T + 0.025, 1.0 + 3 * T + 50e-6)
    assert _plant_late_ms(rows[2:3], truths, DEADLINE) == pytest.approx([25.0])
    assert _plant_late_ms(rows[3:4], truths, DEADLINE) == []


def test_no_answer_at_all_explains_nothing():
    assert _plant_late_ms(_rows(3), _truths([0.003]), DEADLINE) == []
