"""FATROP (hard and soft) against IPOPT on the same NLP: the same optimum, typed statuses, its
multipliers in IPOPT's layout, and nothing written to the working directory."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dcil_opt import Planner, SolveStatus, load_instance
from dcil_opt.worlds import WORLDS
from solvers import FatropOptions, IpoptOptions, make_planner

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
# Two interior-point methods stop at different points within their tolerance (at the studies' 1e-8,
# driving plans differ by ~1e-4): the optimum is compared where both are tight.
TIGHT = 1e-12


def test_planners_follow_the_protocol():
    for name in ("fatrop", "fatrop-soft"):
        assert isinstance(make_planner(name), Planner) and make_planner(name).name == name


@pytest.mark.parametrize("soft", [False, True], ids=["hard", "soft"])
@pytest.mark.parametrize("world", WORLDS)
def test_fatrop_reaches_ipopts_optimum(world, soft):
    instance = load_instance(EXAMPLES / f"{world}.json")
    suffix = "-soft" if soft else ""
    ipopt = make_planner("ipopt" + suffix, options=IpoptOptions(tol=TIGHT, constr_viol_tol=TIGHT))
    fatrop = make_planner("fatrop" + suffix, options=FatropOptions(tol=TIGHT, constr_viol_tol=TIGHT))
    reference, plan = ipopt.plan(instance), fatrop.plan(instance)
    assert reference.status is plan.status is SolveStatus.SOLVED
    assert np.abs(plan.states - reference.states).max() <= 1e-6
    assert np.abs(plan.controls - reference.controls).max() <= 1e-6
    assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-8)
    assert max(plan.violations.values()) <= 1e-8
    if soft:
        assert set(plan.diagnostics["slack_max"]) == set(reference.diagnostics["slack_max"])
    # Multipliers come back in IPOPT's layout, so either solver can warm-start the other.
    assert plan.dual.constraints.shape == reference.dual.constraints.shape
    assert plan.dual.variables.shape == reference.dual.variables.shape


def test_the_wrong_lane_start_is_infeasible_hard_and_recovered_soft(wrong_lane_instance):
    hard = make_planner("fatrop").plan(wrong_lane_instance)
    assert hard.status in (SolveStatus.INFEASIBLE, SolveStatus.MAX_ITER) and not hard.status.is_success
    assert hard.violations["lane_corridor"] > 1.0
    soft = make_planner("fatrop-soft", options=FatropOptions(tol=TIGHT, constr_viol_tol=TIGHT)).plan(wrong_lane_instance)
    reference = make_planner("ipopt-soft", options=IpoptOptions(tol=TIGHT, constr_viol_tol=TIGHT)).plan(wrong_lane_instance)
    assert soft.status is reference.status is SolveStatus.SOLVED
    assert soft.diagnostics["slack_max"]["lane_corridor"] == pytest.approx(
        reference.diagnostics["slack_max"]["lane_corridor"], rel=1e-6)
    assert np.abs(soft.states - reference.states).max() <= 1e-6


def test_the_iteration_cap_is_a_typed_status(driving_instance):
    plan = make_planner("fatrop", options=FatropOptions(max_iter=2)).plan(driving_instance)
    assert plan.status is SolveStatus.MAX_ITER and plan.iterations == 2
    assert plan.states.shape == (driving_instance.world.horizon + 1, 4)


@pytest.mark.parametrize("cap", [2, 3, 5])
def test_max_iter_caps_the_iterations_as_ipopts_does(robot_instance, cap):
    # FATROP's own limit N runs N + 1 iterations; FatropOptions.max_iter is the most a solve takes.
    fatrop = make_planner("fatrop", options=FatropOptions(max_iter=cap)).plan(robot_instance)
    ipopt = make_planner("ipopt", options=IpoptOptions(max_iter=cap)).plan(robot_instance)
    assert fatrop.status is ipopt.status is SolveStatus.MAX_ITER
    assert fatrop.iterations == ipopt.iterations == cap


@pytest.mark.parametrize("cap", [1, -1, 2.5, True])
def test_a_cap_fatrop_cannot_keep_is_refused_naming_it(cap):
    with pytest.raises(ValueError, match="FatropOptions.max_iter"):
        FatropOptions(max_iter=cap)


def test_a_cap_of_the_iterations_a_solve_needs_still_converges(robot_instance):
    needed = make_planner("fatrop").plan(robot_instance)
    capped = make_planner("fatrop", options=FatropOptions(max_iter=needed.iterations)).plan(robot_instance)
    assert capped.status is SolveStatus.SOLVED and capped.iterations == needed.iterations


def test_a_warm_start_at_the_optimum_converges_at_once(robot_instance):
    planner = make_planner("fatrop")
    cold = planner.plan(robot_instance)
    warm = planner.plan(robot_instance, cold)
    assert warm.status is SolveStatus.SOLVED and warm.iterations < cold.iterations
    assert np.abs(warm.states - cold.states).max() <= 1e-6


def test_building_and_solving_write_no_file(tmp_path, monkeypatch, robot_world):
    monkeypatch.chdir(tmp_path)
    from solvers.fatrop import FatropPlanner

    # Options no other test uses: this structure is compiled here, in this working directory.
    planner = FatropPlanner(FatropOptions(tol=1.1e-8))
    instance = load_instance(EXAMPLES / "robot.json")
    assert planner.plan(instance).status is SolveStatus.SOLVED
    assert os.listdir(tmp_path) == []
