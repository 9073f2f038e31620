"""The tracking error budget (tools/stewart_hil/budget.py, docs/control.md "Error budget"): the
circle meets its goal of 1 um rms with PD and LQR at 500 Hz, the lines add up in quadrature to the
measured rms within what the run-to-run scatter allows, and each measure the controller takes
(the actuator lag modelled, error-feedback rounding) is worth more than that scatter."""

from __future__ import annotations

import math

import pytest
from stewart_hil.experiments import budget

# 1 um rms = 10 encoder counts (the goal for the exact model at 500 Hz, docs/control.md).
GOAL_RMS_M = 1e-6


@pytest.mark.parametrize("outer_loop", ["lqr", "pd"])
def test_the_circle_tracks_within_one_micrometre_rms(outer_loop):
    r = budget.sil({}, outer_loop, 500.0)
    assert r["state"] == "stopped" and not r["reaction"], r
    assert r["rms_error_m"] <= GOAL_RMS_M, r


def test_the_budget_adds_up_within_its_scatter():
    b = budget.measure("lqr", 500.0)
    n, sigma = b["nominal"].rms_m, b["scatter_m"]
    # Each of the k effect runs and the floor carries the nominal's scatter sigma: the sum of
    # squares n^2 - r_i^2 then errs by about 2 n sigma per term, the quadrature sum by
    # sqrt(k + 1) sigma. Three of those is the bound; interactions beyond it would fail it.
    k = len(b["effects"])
    bound = 3.0 * math.sqrt(k + 1) * sigma
    assert abs(b["quadrature_sum_m"] - n) <= bound, (b["quadrature_sum_m"], n, bound)
    # The scatter resolves the lines: it is a small part of the nominal.
    assert sigma < 0.1 * n, (sigma, n)
    by_name = {m.name: m for m in b["measures"]}
    rounding = by_name["plain rounding instead of error feedback"].rms_m
    assert rounding > n + 3.0 * sigma, (rounding, n, sigma)
    # The lag model's worth shows without the disturbance observer, which otherwise takes up
    # much of the lag's effect (docs/control.md "Error budget").
    off = by_name["disturbance observer off"].rms_m
    lag = by_name["disturbance observer off, lag not modelled"].rms_m
    assert lag > off + 3.0 * sigma, (lag, off, sigma)
