"""Summaries, paired differences, recovery and the results document's helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from sims.metrics import recovery
from studies.results import paired_difference, plain, summarise, without_timing


def test_summary_of_known_values():
    summary = summarise([1.0, 2.0, 3.0, None, float("nan")])
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert summary["n"] == 3 and summary["mean"] == pytest.approx(2.0) and summary["std"] == pytest.approx(1.0)
    assert summary["ci95_low"] == pytest.approx(2.0 - half) and summary["ci95_high"] == pytest.approx(2.0 + half)
    assert summarise([True, False, True, True])["mean"] == pytest.approx(0.75)  # a rate
    assert summarise([])["mean"] is None and summarise([])["n"] == 0
    assert summarise([5.0]) == {"mean": 5.0, "std": 0.0, "ci95_low": 5.0, "ci95_high": 5.0, "n": 1}


def test_paired_difference_uses_pairs_not_groups():
    treatment, control = [10.0, 20.0, 30.0], [9.0, 19.0, 29.5]
    difference = paired_difference(treatment, control)
    assert difference["mean"] == pytest.approx(np.mean([1.0, 1.0, 0.5]))
    assert difference["ci95_low"] > 0  # consistent small gain, although the groups overlap widely
    with pytest.raises(ValueError):
        paired_difference([1.0], [1.0, 2.0])


def test_recovery_needs_to_stay_inside():
    dt = 0.1
    back_and_held = recovery([0.5, 0.3, 0.0] + [0.0] * 10, dt)
    assert back_and_held.recovered and back_and_held.time_to_recover_s == pytest.approx(0.2)
    assert back_and_held.max_violation_m == 0.5 and back_and_held.integrated_violation_m_s == pytest.approx(0.08)
    leaves_again = recovery([0.5, 0.0, 0.0, 0.2] + [0.0] * 3, dt)  # back at k = 4, but only 0.3 s left
    assert not leaves_again.recovered and leaves_again.time_to_recover_s is None
    assert recovery([0.5, 0.0], dt, reached_goal=True).recovered
    never = recovery([0.5] * 20, dt)
    assert not never.recovered and never.integrated_violation_m_s == pytest.approx(1.0)


def test_plain_and_without_timing():
    document = {"a": np.float64(1.5), "b": np.array([1, 2]), "c": float("inf"), "timing": {"x": 1},
                "created": "now", "rows": [{"timing": 3, "keep": True}]}
    cleaned = without_timing(plain(document))
    assert cleaned == {"a": 1.5, "b": [1, 2], "c": None, "rows": [{"keep": True}]}
