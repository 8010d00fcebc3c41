"""Summaries (Wilson, Student t, Newcombe's paired interval), recovery and the results document's helpers."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import optimize, stats

from sims.metrics import recovery
from solvers import IpoptOptions
from studies.framework.collect import seed_table
from studies.framework.episodes import STUDY_FATROP, STUDY_IPOPT, STUDY_QP
from studies.framework.results import (newcombe_paired_interval, paired_difference, paired_relative_change, plain,
                                       summarise, summarise_seeds, wilson_interval, without_timing)
from studies.worlds import STUDY_WORLDS, study_world

from .conftest import STUDIES

RATES = {"goal_reached", "collision", "success", "recovered", "first_step_failed", "first_step_infeasible",
         "planner_error"}


def test_summary_of_known_values():
    summary = summarise([1.0, 2.0, 3.0, None, float("nan")])
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert summary["n"] == 3 and summary["mean"] == pytest.approx(2.0) and summary["std"] == pytest.approx(1.0)
    assert summary["ci95_low"] == pytest.approx(2.0 - half) and summary["ci95_high"] == pytest.approx(2.0 + half)
    assert summary["interval"] == "student-t"
    rate = summarise([True, False, True, True])
    assert rate["mean"] == pytest.approx(0.75) and rate["interval"] == "wilson"
    assert summarise([])["mean"] is None and summarise([])["n"] == 0 and summarise([])["interval"] == "undefined"


def test_a_bounded_metric_keeps_its_interval_inside_its_range():
    # Eleven completed routes and one at 8 %: the plain t interval passes 100 %.
    scores = [100.0] * 11 + [8.0]
    plain_t = summarise(scores)
    assert plain_t["ci95_high"] > 100.0
    bounded = summarise(scores, value_range=(0.0, 100.0))
    assert bounded["interval"] == "student-t-in-range"
    assert bounded["ci95_high"] == 100.0 and bounded["ci95_low"] == pytest.approx(plain_t["ci95_low"])
    assert bounded["mean"] == plain_t["mean"] and bounded["std"] == plain_t["std"]
    # Inside the range nothing moves; below 2 values it stays undefined; a rate keeps Wilson.
    inside, plain = summarise([40.0, 50.0, 60.0], value_range=(0.0, 100.0)), summarise([40.0, 50.0, 60.0])
    assert inside["ci95_low"] == plain["ci95_low"] and inside["ci95_high"] == plain["ci95_high"]
    assert summarise([7.0], value_range=(0.0, 100.0))["interval"] == "undefined"
    assert summarise([True, False], value_range=(0.0, 100.0))["interval"] == "wilson"
    assert summarise([0.0, 0.0, 3.0], value_range=(0.0, math.inf))["ci95_low"] == 0.0  # a count's lower end
    with pytest.raises(ValueError, match="outside their range"):
        summarise([50.0, 101.0], value_range=(0.0, 100.0))


def _clustered_rows() -> list[dict]:
    """Three seeds of 12 routes: seed 0 completes 11, seed 1 completes 1, seed 2 completes 6 (one
    route's score missing)."""
    rows = []
    for seed, completed in ((0, 11), (1, 1), (2, 6)):
        for route in range(12):
            score = None if (seed, route) == (2, 0) else (100.0 if route < completed else 20.0)
            rows.append({"seed": seed, "episode_id": f"route{route}", "success": route < completed,
                         "driving_score": score})
    return rows


def test_the_seed_summary_takes_the_training_seed_as_the_unit():
    rows = _clustered_rows()
    seeds = summarise_seeds(rows, ("success", "driving_score"), {"driving_score": (0.0, 100.0)})
    rates = np.array([11, 1, 6]) / 12
    half = stats.t.ppf(0.975, 2) * rates.std(ddof=1) / math.sqrt(3)
    success = seeds["success"]
    assert success["n"] == 3 and success["interval"] == "student-t-over-seeds"
    assert success["mean"] == pytest.approx(rates.mean()) and success["std"] == pytest.approx(rates.std(ddof=1))
    # A rate's interval over seeds is cut to [0, 1]: three so different seeds leave it everything.
    assert rates.mean() - half < 0 and rates.mean() + half > 1
    assert (success["ci95_low"], success["ci95_high"]) == (0.0, 1.0)
    close = summarise_seeds([row for row in rows if row["seed"] != 1], ("success",))["success"]
    two = np.array([11, 6]) / 12
    two_half = stats.t.ppf(0.975, 1) * two.std(ddof=1) / math.sqrt(2)
    assert close["ci95_low"] == pytest.approx(max(0.0, two.mean() - two_half))
    assert close["ci95_high"] == pytest.approx(min(1.0, two.mean() + two_half))
    # The missing score is left out of its seed's mean, not counted as 0.
    scores = np.array([(11 * 100 + 20) / 12, (100 + 11 * 20) / 12, (5 * 100 + 6 * 20) / 11])
    assert seeds["driving_score"]["mean"] == pytest.approx(scores.mean())
    # The 36 routes as independent draws give a far narrower interval than the 3 seeds do.
    pooled = summarise([row["success"] for row in rows])
    assert pooled["ci95_high"] - pooled["ci95_low"] < 0.5 * (success["ci95_high"] - success["ci95_low"])
    one_seed = summarise_seeds([row for row in rows if row["seed"] == 0], ("success",))["success"]
    assert one_seed["n"] == 1 and one_seed["interval"] == "undefined" and one_seed["ci95_low"] is None
    assert one_seed["mean"] == pytest.approx(11 / 12)


def test_the_seed_table_lists_the_methods_with_two_seeds_or_more():
    rows = _clustered_rows()
    ranges = study_world("driving").value_ranges
    metrics = study_world("driving").metrics
    section = {"methods": {"dcil": {"seed_metrics": summarise_seeds(rows, metrics, ranges)},
                           "ipopt": {"seed_metrics": summarise_seeds([r for r in rows if r["seed"] == 0], metrics,
                                                                     ranges)}}}
    table = seed_table("driving", section, "closed_loop")
    assert table is not None and len(table.rows) == 1 and table.rows[0][1] == 3
    success = table.rows[0][2]
    assert success.mean == pytest.approx(100 * 18 / 36) and (success.low, success.high) == (0.0, 100.0)
    assert seed_table("driving", {"methods": {"ipopt": section["methods"]["ipopt"]}}, "closed_loop") is None


def test_every_study_world_range_names_one_of_its_metrics():
    # The values themselves are checked where they are summarised: a value outside its range raises.
    for name in STUDY_WORLDS:
        world = study_world(name)
        for metric, (lowest, highest) in world.value_ranges.items():
            assert metric in world.metrics or metric in world.expert_relative, (name, metric)
            assert lowest < highest


@pytest.mark.parametrize("values", [[5.0], [True], [np.bool_(False), None], [float("nan"), 2.0]])
def test_fewer_than_two_samples_leave_the_interval_undefined(values):
    summary = summarise(values)
    assert summary["n"] == 1 and summary["interval"] == "undefined"
    assert summary["ci95_low"] is None and summary["ci95_high"] is None and summary["std"] is None
    assert paired_difference(values, values)["interval"] == "undefined"


@pytest.mark.parametrize("successes, n, low, high", [
    (5, 6, 0.4365, 0.9699), (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (1, 1, 0.2065, 1.0), (21, 44, 0.3375, 0.6206),
])
def test_wilson_known_values(successes, n, low, high):
    assert wilson_interval(successes, n) == pytest.approx((low, high), abs=1e-4)
    summary = summarise([True] * successes + [False] * (n - successes)) if n > 1 else None
    if summary is not None:
        assert (summary["ci95_low"], summary["ci95_high"]) == pytest.approx((low, high), abs=1e-4)


@pytest.mark.parametrize("successes, n", [(1, 7), (3, 7), (6, 7), (13, 50), (49, 50)])
def test_wilson_inverts_the_score_test(successes, n):
    """The bounds are the proportions q where |p - q| = z sqrt(q (1 - q) / n), found by root finding."""
    p, z = successes / n, stats.norm.ppf(0.975)

    def score(q: float) -> float:
        return (p - q) ** 2 - z ** 2 * q * (1 - q) / n

    roots = optimize.brentq(score, 1e-12, p), optimize.brentq(score, p, 1 - 1e-12)
    assert wilson_interval(successes, n) == pytest.approx(roots, abs=1e-9)


@pytest.mark.parametrize("table, low, high", [
    # Worked out by hand from Newcombe (1998), method 10: Wilson limits of both marginals, phi
    # corrected for continuity. They cover all three branches of phi: AD - BC < 0, in [0, n/2], > n/2.
    ((36, 12, 2, 0), 0.0569, 0.3404),  # Newcombe's first example: difference 0.2
    ((1, 1, 7, 12), -0.5069, -0.0256),
    ((59, 6, 16, 80), -0.1186, -0.0046),
    ((12, 9, 2, 21), 0.0112, 0.2954),  # difference 7/44 = 0.1591
])
def test_newcombe_paired_worked_examples(table, low, high):
    assert newcombe_paired_interval(*table) == pytest.approx((low, high), abs=1e-4)
    both, only_treatment, only_control, neither = table
    treatment = [True] * (both + only_treatment) + [False] * (only_control + neither)
    control = [True] * both + [False] * only_treatment + [True] * only_control + [False] * neither
    difference = paired_difference(treatment, control)
    assert difference["interval"] == "newcombe-paired" and difference["n"] == sum(table)
    assert difference["mean"] == pytest.approx((only_treatment - only_control) / sum(table))
    assert (difference["ci95_low"], difference["ci95_high"]) == pytest.approx((low, high), abs=1e-4)


@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_stays_inside_zero_one(case):
    successes, n = case
    low, high = wilson_interval(successes, n)
    assert 0.0 <= low <= successes / n <= high <= 1.0 and high > low


@given(st.lists(st.booleans(), min_size=2, max_size=60))
def test_rate_summaries_stay_inside_zero_one(values):
    summary = summarise(values)
    assert summary["interval"] == "wilson"
    assert 0.0 <= summary["ci95_low"] <= summary["mean"] <= summary["ci95_high"] <= 1.0


@given(st.tuples(*[st.integers(0, 30)] * 4).filter(lambda t: sum(t) >= 1))
def test_newcombe_paired_stays_inside_minus_one_one(table):
    low, high = newcombe_paired_interval(*table)
    difference = (table[1] - table[2]) / sum(table)
    assert -1.0 <= low <= difference + 1e-12 and difference - 1e-12 <= high <= 1.0


def test_kind_comes_from_the_values_or_the_caller():
    assert summarise([1.0, 0.0, 1.0])["interval"] == "student-t"  # 0/1 numbers are not booleans
    assert summarise([1.0, 0.0, 1.0], kind="rate")["interval"] == "wilson"
    assert summarise([1, 2, 3])["interval"] == "student-t"  # counts (e.g. iterations)
    with pytest.raises(ValueError, match="mix"):
        summarise([True, 0.5])
    with pytest.raises(ValueError, match="rate"):
        summarise([0.5, 1.0], kind="rate")
    assert paired_difference([1.0, 0.0], [0.0, 0.0])["interval"] == "student-t"
    assert paired_difference([1.0, 0.0], [0.0, 0.0], kind="rate")["interval"] == "newcombe-paired"


def test_paired_difference_uses_pairs_not_groups():
    treatment, control = [10.0, 20.0, 30.0], [9.0, 19.0, 29.5]
    difference = paired_difference(treatment, control)
    assert difference["mean"] == pytest.approx(np.mean([1.0, 1.0, 0.5]))
    assert difference["ci95_low"] > 0  # consistent small gain, although the groups overlap widely
    assert difference["interval"] == "student-t"
    assert paired_difference([1.0, None, 3.0], [0.5, 2.0, None])["n"] == 1  # pairs with a missing side drop out
    with pytest.raises(ValueError):
        paired_difference([1.0], [1.0, 2.0])


def test_paired_relative_change_is_the_ratio_of_the_means_with_the_delta_method_interval():
    control = np.array([60.0, 80.0, 90.0, 100.0])
    exact = paired_relative_change(list(0.85 * control), list(control))
    assert exact["mean"] == pytest.approx(-15.0) and exact["interval"] == "delta-method-ratio"
    assert exact["ci95_low"] == pytest.approx(-15.0) and exact["ci95_high"] == pytest.approx(-15.0)  # no spread
    treatment = [50.0, 70.0, 95.0, 85.0]
    ratio = np.mean(treatment) / control.mean()
    z = (np.array(treatment) - ratio * control) / control.mean()
    half = 100 * stats.t.ppf(0.975, 3) * z.std(ddof=1) / 2.0  # sqrt(4 pairs)
    summary = paired_relative_change(treatment, list(control))
    assert summary["mean"] == pytest.approx(100 * (ratio - 1))
    assert (summary["ci95_low"], summary["ci95_high"]) == pytest.approx((summary["mean"] - half, summary["mean"] + half))
    assert paired_relative_change([1.0, None, 3.0], [2.0, 2.0, None])["interval"] == "undefined"  # one pair left
    assert paired_relative_change([1.0, 2.0], [0.0, 0.0])["mean"] is None  # no change relative to a mean of 0
    with pytest.raises(ValueError):
        paired_relative_change([1.0], [1.0, 2.0])


def test_paired_relative_change_covers_the_true_ratio_about_95_percent_of_the_time():
    # Paired scores whose true means differ by -15 %, correlated within a pair as two arms on one episode.
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(2000):
        episode = rng.normal(90.0, 8.0, 36)
        summary = paired_relative_change(list(0.85 * episode + rng.normal(0.0, 6.0, 36)), list(episode))
        covered += summary["ci95_low"] <= -15.0 <= summary["ci95_high"]
    assert 0.93 <= covered / 2000 <= 0.97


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


def test_every_study_records_its_commit(smoke_runs):
    """The provenance that the rerun comparisons leave out (tests/studies/conftest.py, world_part)."""
    for name in STUDIES:
        commit = json.loads((smoke_runs[name] / "results.json").read_text())["git_commit"]
        assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?|unknown", commit), (name, commit)


def test_every_study_records_the_closed_loop_solver_settings(smoke_runs):
    """IPOPT's, FATROP's and the QP layer's settings are knobs of every closed-loop figure; the IPOPT
    budget is CPU time, so a study's rows do not depend on what else shares the machine."""
    for name in STUDIES:
        solvers = json.loads((smoke_runs[name] / "results.json").read_text())["config"]["solvers"]
        assert solvers == {"ipopt": plain(STUDY_IPOPT), "fatrop": plain(STUDY_FATROP), "qp": plain(STUDY_QP)}, name
    assert STUDY_IPOPT.max_cpu_time_s == 2.0 and STUDY_IPOPT.max_wall_time_s == IpoptOptions.max_wall_time_s


def test_every_study_summarises_rates_as_booleans(smoke_runs):
    """The rows carry rates as booleans, so every stored summary is what :func:`summarise` gives on
    the rows (Wilson for the rates), and the loss ablation's rate differences are paired as rates."""
    for name in STUDIES:
        result = json.loads((smoke_runs[name] / "results.json").read_text())
        for world_name, world in result["worlds"].items():
            for entry in world["methods"].values():
                for metric, summary in entry["metrics"].items():
                    values = [row.get(metric) for row in entry["episodes"]]
                    if metric in RATES:
                        assert all(isinstance(v, bool) for v in values), (name, metric)
                    assert summary == pytest.approx(summarise(values)), (name, metric)
                if name == "runtime":
                    continue  # its rows are timed first steps, not closed-loop episodes: no seed summaries
                ranges = study_world(world_name).value_ranges
                expected = summarise_seeds(entry["episodes"], list(entry["metrics"]), ranges)
                assert set(entry["seed_metrics"]) == set(expected), name
                for metric, summary in entry["seed_metrics"].items():
                    assert summary == pytest.approx(expected[metric]), (name, metric)
    ablation = json.loads((smoke_runs["loss_ablation"] / "results.json").read_text())
    for world, methods in ablation["comparisons"]["squared_minus_unsquared"].items():
        for method, differences in methods.items():
            runs = {norm: {(r["seed"], r["episode_id"]): r
                           for r in ablation["worlds"][world]["methods"][f"{method}/{norm}"]["episodes"]}
                    for norm in ("squared", "unsquared")}
            keys = sorted(set(runs["squared"]) & set(runs["unsquared"]))
            for metric, difference in differences["over_pairs"].items():
                squared = [runs["squared"][k].get(metric) for k in keys]
                unsquared = [runs["unsquared"][k].get(metric) for k in keys]
                assert difference == pytest.approx(paired_difference(squared, unsquared)), (world, method, metric)
                assert differences["relative_over_pairs"][metric] == pytest.approx(
                    paired_relative_change(squared, unsquared)), (world, method, metric)
