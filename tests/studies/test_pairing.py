"""Paired differences between two arms of a study, on hand-built rows with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from studies.framework.pairing import (arm_comparison, difference_lines, key_metrics, keyed_rows, paired_metrics,
                                       seed_differences, seed_relative_changes)
from studies.framework.results import newcombe_paired_interval, paired_relative_change


def _row(seed: int, episode: str, success: bool, score: float) -> dict:
    return {"seed": seed, "episode_id": episode, "success": success, "driving_score": score}


def test_pairs_by_seed_and_episode_and_leaves_out_what_one_arm_lacks():
    treatment = [_row(0, "a", True, 90.0), _row(0, "b", False, 40.0), _row(1, "a", True, 80.0)]
    # Listed in another order, with an episode the treatment never ran (seed 1, "c").
    control = [_row(1, "c", True, 100.0), _row(1, "a", True, 70.0), _row(0, "b", False, 50.0),
               _row(0, "a", False, 30.0)]
    paired = paired_metrics(keyed_rows(treatment), keyed_rows(control), ("success", "driving_score"))
    success, score = paired["success"], paired["driving_score"]
    assert success["n"] == score["n"] == 3
    assert success["mean"] == pytest.approx(1 / 3)  # only (0, a) differs: True against False
    # The paired 2x2 table (both, only treatment, only control, neither) = (1, 1, 0, 1).
    assert success["interval"] == "newcombe-paired"
    assert (success["ci95_low"], success["ci95_high"]) == pytest.approx(newcombe_paired_interval(1, 1, 0, 1))
    assert score["mean"] == pytest.approx((60.0 - 10.0 + 10.0) / 3)  # 90-30, 40-50, 80-70
    assert score["interval"] == "student-t"


def test_a_missing_value_drops_only_that_pair():
    treatment = [_row(0, "a", True, 90.0), _row(0, "b", True, None)]
    control = [_row(0, "a", True, 80.0), _row(0, "b", False, 10.0)]
    paired = paired_metrics(keyed_rows(treatment), keyed_rows(control), ("success", "driving_score"))
    assert paired["success"]["n"] == 2 and paired["driving_score"]["n"] == 1
    assert paired["driving_score"]["ci95_low"] is None  # one pair: no interval


def test_the_printed_lines_name_the_difference_and_the_pairs():
    paired = paired_metrics(keyed_rows([_row(0, "a", True, 90.0)]), keyed_rows([_row(0, "a", True, 80.0)]),
                            ("driving_score", "success"))
    lines = difference_lines("dcil - method", {"driving": {"sl": paired}})
    assert lines[0].startswith("dcil - method")
    assert "driving_score: +10.000 [CI undefined] over 1 pairs" in lines[1]


def test_seed_differences_take_each_seeds_means_then_student_t_within_the_difference_range():
    treatment = [_row(0, "a", True, 90.0), _row(0, "b", True, 70.0), _row(1, "a", False, 20.0),
                 _row(1, "b", True, 60.0), _row(2, "a", True, 100.0), _row(2, "b", True, 100.0)]
    control = [_row(0, "a", False, 40.0), _row(0, "b", True, 60.0), _row(1, "a", False, 30.0),
               _row(1, "b", False, 10.0), _row(2, "a", True, 100.0), _row(2, "b", True, 90.0)]
    per_seed, summary = seed_differences(keyed_rows(treatment), keyed_rows(control), "driving_score", (0.0, 100.0))
    assert per_seed == pytest.approx([30.0, 20.0, 5.0])  # (90+70)/2-(40+60)/2, (20+60)/2-(30+10)/2, 100-95
    assert summary["n"] == 3 and summary["mean"] == pytest.approx(55 / 3)
    half = 4.302652729911275 * np.std([30.0, 20.0, 5.0], ddof=1) / np.sqrt(3)  # t(0.975, 2)
    assert (summary["ci95_low"], summary["ci95_high"]) == pytest.approx((55 / 3 - half, 55 / 3 + half))
    rates, rate_summary = seed_differences(keyed_rows(treatment), keyed_rows(control), "success", (0.0, 1.0))
    assert rates == pytest.approx([0.5, 0.5, 0.0])
    assert -1.0 <= rate_summary["ci95_low"] and rate_summary["ci95_high"] <= 1.0  # a difference of two rates


def test_a_seed_without_values_is_left_out_of_the_summary():
    treatment = [_row(0, "a", True, 90.0), _row(1, "a", True, None), _row(2, "a", True, 50.0)]
    control = [_row(0, "a", True, 80.0), _row(1, "a", True, 70.0), _row(2, "a", True, 40.0)]
    per_seed, summary = seed_differences(keyed_rows(treatment), keyed_rows(control), "driving_score", (0.0, 100.0))
    assert per_seed[0] == pytest.approx(10.0) and np.isnan(per_seed[1]) and per_seed[2] == pytest.approx(10.0)
    assert summary["n"] == 2 and summary["mean"] == pytest.approx(10.0)


def test_seed_relative_changes_are_each_seeds_change_of_the_means_in_percent():
    treatment = [_row(0, "a", True, 80.0), _row(0, "b", True, 90.0), _row(1, "a", True, 45.0),
                 _row(2, "a", True, 0.0)]
    control = [_row(0, "a", True, 100.0), _row(0, "b", True, 100.0), _row(1, "a", True, 50.0),
               _row(2, "a", True, 0.0)]
    per_seed, summary = seed_relative_changes(keyed_rows(treatment), keyed_rows(control), "driving_score",
                                              (0.0, 100.0))
    assert per_seed[:2] == pytest.approx([-15.0, -10.0]) and np.isnan(per_seed[2])  # a control mean of 0
    assert summary["n"] == 2 and summary["mean"] == pytest.approx(-12.5)
    assert summary["ci95_low"] >= -100.0  # a mean of a score >= 0 cannot fall by more than 100 %


def test_arm_comparison_holds_differences_and_relative_changes_of_every_key_metric():
    treatment = [_row(s, e, True, 85.0 + s + i) for s in range(3) for i, e in enumerate("abc")]
    control = [_row(s, e, s != 1, 100.0 + s + i) for s in range(3) for i, e in enumerate("abc")]
    comparison = arm_comparison(keyed_rows(treatment), keyed_rows(control), "driving")
    metrics = set(key_metrics("driving"))
    assert set(comparison) == {"over_pairs", "per_seed", "over_seeds", "relative_over_pairs", "relative_per_seed",
                               "relative_over_seeds"}
    assert all(set(part) == metrics for part in comparison.values())
    assert comparison["over_pairs"]["driving_score"]["mean"] == pytest.approx(-15.0)
    expected = paired_relative_change([r["driving_score"] for r in treatment], [r["driving_score"] for r in control])
    assert comparison["relative_over_pairs"]["driving_score"] == pytest.approx(expected)
    assert comparison["relative_per_seed"]["driving_score"] == pytest.approx(
        [100 * (86 / 101 - 1), 100 * (87 / 102 - 1), 100 * (88 / 103 - 1)])
    # Seed 1's control never succeeds: no relative change there, and the summary rests on the other two.
    success = comparison["relative_per_seed"]["success"]
    assert success[0] == success[2] == 0.0 and np.isnan(success[1])
    assert comparison["relative_over_seeds"]["success"]["n"] == 2
