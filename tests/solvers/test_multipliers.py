"""Multiplier estimates from one SQP step's QP (solvers.multipliers)."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import Plan, SolveStatus
from solvers import make_planner
from solvers.multipliers import sqp_multipliers


@pytest.mark.parametrize("fixture", ["robot_instance", "driving_instance"])
def test_at_ipopts_optimum_the_estimate_is_ipopts_multipliers(fixture, request):
    """At a KKT point the QP's step is zero and its duals solve IPOPT's stationarity: the same
    multipliers, up to the two solvers' tolerances (measured: 5e-7 robot, 3.6e-5 driving, relative)."""
    instance = request.getfixturevalue(fixture)
    optimum = make_planner("ipopt").plan(instance)
    estimate = sqp_multipliers(instance, optimum)
    assert optimum.status is SolveStatus.SOLVED and estimate is not None
    exact = optimum.dual.constraints
    assert np.abs(estimate.constraints - exact).max() <= 1e-4 * max(1.0, np.abs(exact).max())
    assert np.all(estimate.variables == 0) and estimate.variables.shape == optimum.dual.variables.shape


def test_an_infeasible_linearisation_gives_no_estimate(wrong_lane_instance):
    start = make_planner("ipopt-soft").plan(wrong_lane_instance)  # a plan from the wrong lane
    assert sqp_multipliers(wrong_lane_instance, start) is None


def test_non_finite_data_gives_no_estimate(robot_instance):
    nan_plan = Plan(np.full((11, 3), np.nan), np.zeros((10, 2)), SolveStatus.SOLVED)
    assert sqp_multipliers(robot_instance, nan_plan) is None
