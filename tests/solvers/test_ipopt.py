"""IPOPT (hard) and IPOPT with L1 slacks on problems whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import NUMPY, Planner, RobotWorld, SolveStatus
from solvers import IpoptOptions, IpoptPlanner, SoftConstraints, make_planner

from ..conftest import straight_lane


def straight_reference(world: RobotWorld, speed: float) -> np.ndarray:
    k = np.arange(world.horizon + 1)
    return np.stack([speed * world.dt * k, np.zeros_like(k, float), np.zeros_like(k, float)], axis=1)


def test_planners_follow_the_protocol():
    for name in ("ipopt", "ipopt-soft"):
        assert isinstance(make_planner(name), Planner)


def test_reference_optimum_is_feasible_and_a_kkt_point(robot_world):
    """Imitate a reference that drives straight through an obstacle: IPOPT must bend around it."""
    reference = straight_reference(robot_world, speed=1.0)
    instance = robot_world.instance([0, 0, 0], [3, 0], [[4.2, 0.3, 0.5]], previous_control=[1.0, 0.0],
                                    reference_states=reference)
    plan = make_planner("ipopt").plan(instance)
    assert plan.status is SolveStatus.SOLVED
    assert max(plan.violations.values()) <= 1e-6
    assert plan.violations["dynamics"] <= 1e-9
    assert plan.diagnostics["primal_infeasibility"] <= 1e-6
    assert plan.diagnostics["dual_infeasibility"] <= 1e-6
    # Independent first-order check with CasADi's multipliers: grad f + J^T lambda = 0,
    # lambda >= 0 on inequalities and complementary to them.
    nlp = robot_world.nlp()
    import casadi as ca
    from dcil_opt.ops import array_to_symbolic, symbolic_to_array

    y_sym, p_sym = ca.SX.sym("y", nlp.n_y), ca.SX.sym("p", nlp.n_p)
    objective = array_to_symbolic(nlp.objective(symbolic_to_array(y_sym), symbolic_to_array(p_sym)))
    gradient = ca.Function("grad", [y_sym, p_sym], [ca.gradient(objective, y_sym)])
    y = nlp.variables.join(plan.states, plan.controls, NUMPY)
    p = instance.parameter_vector
    jacobian = np.vstack([np.asarray(nlp.casadi.jacobian_equalities(y, p)),
                          np.asarray(nlp.casadi.jacobian_inequalities(y, p))])
    # The obstacle constraint is active at the optimum, so the reference is not reachable.
    assert np.max(nlp.group_values(y, p)["obstacles"]) > -1e-6
    assert plan.objective > 1e-2
    multipliers = plan.dual.constraints
    stationarity = np.asarray(gradient(y, p)).ravel() + jacobian.T @ multipliers
    assert np.max(np.abs(stationarity)) <= 1e-6
    inequality_multipliers = multipliers[nlp.n_h:]
    g = nlp.inequalities(y, p)
    assert np.min(inequality_multipliers) >= -1e-8
    assert np.max(np.abs(inequality_multipliers * g)) <= 1e-6


def test_feasible_reference_is_its_own_optimum(robot_world):
    """A reference that is dynamically consistent and within every bound is the optimum, d = 0."""
    reference = straight_reference(robot_world, speed=0.5)
    instance = robot_world.instance([0, 0, 0], [9, 9], previous_control=[0.5, 0.0], reference_states=reference)
    plan = make_planner("ipopt").plan(instance)
    assert plan.status is SolveStatus.SOLVED
    np.testing.assert_allclose(plan.states, reference, atol=1e-6)
    np.testing.assert_allclose(plan.controls, np.tile([0.5, 0.0], (robot_world.horizon, 1)), atol=1e-6)
    assert plan.objective <= 1e-10


def test_reference_beyond_the_speed_limit_saturates_at_the_bound(robot_world):
    """Chasing a 2 m/s reference with v <= 1 m/s: the closed-form optimum is v = 1 throughout."""
    instance = robot_world.instance([0, 0, 0], [9, 9], previous_control=[1.0, 0.0],
                                    reference_states=straight_reference(robot_world, speed=2.0))
    plan = make_planner("ipopt").plan(instance)
    assert plan.status is SolveStatus.SOLVED
    np.testing.assert_allclose(plan.controls[:, 0], 1.0, atol=1e-6)
    np.testing.assert_allclose(plan.states[:, 0], robot_world.dt * np.arange(robot_world.horizon + 1), atol=1e-6)
    np.testing.assert_allclose(plan.states[:, 1:], 0.0, atol=1e-6)


def test_task_cost_reaches_towards_the_goal_within_rate_limits(robot_instance, robot_world):
    plan = make_planner("ipopt").plan(robot_instance)
    assert plan.status is SolveStatus.SOLVED
    assert max(plan.violations.values()) <= 1e-6
    accelerations = np.diff(np.concatenate([[0.5], plan.controls[:, 0]])) / robot_world.dt
    assert np.all(np.abs(accelerations) <= 0.2 + 1e-6)
    goal = np.array([8.0, 0.5])
    # At most ~2.4 m of travel fit in 3 s from 0.5 m/s at 0.2 m/s^2; most of it is progress.
    assert np.linalg.norm(plan.states[-1, :2] - goal) < np.linalg.norm(goal) - 1.5


def test_iteration_limit_is_a_status_not_an_exception(robot_instance):
    plan = IpoptPlanner(IpoptOptions(max_iter=2)).plan(robot_instance)
    assert plan.status is SolveStatus.MAX_ITER
    assert plan.iterations == 2
    assert plan.diagnostics["return_status"] == "Maximum_Iterations_Exceeded"


def test_cpu_time_limit_is_a_status_and_a_loose_one_changes_nothing(robot_instance):
    stopped = IpoptPlanner(IpoptOptions(max_cpu_time_s=1e-9)).plan(robot_instance)
    assert stopped.status is SolveStatus.TIME_LIMIT
    assert stopped.diagnostics["return_status"] == "Maximum_CpuTime_Exceeded"
    # The studies' budget (2 s of CPU) never binds on a normal step: the same plan as without one.
    budgeted = IpoptPlanner(IpoptOptions(max_cpu_time_s=2.0)).plan(robot_instance)
    unlimited = IpoptPlanner(IpoptOptions()).plan(robot_instance)
    assert budgeted.status is SolveStatus.SOLVED and budgeted.iterations == unlimited.iterations
    np.testing.assert_array_equal(budgeted.controls, unlimited.controls)


def test_primal_dual_warm_start_saves_iterations(robot_instance):
    cold = make_planner("ipopt").plan(robot_instance)
    warm_planner = IpoptPlanner(IpoptOptions(warm_start_init_point=True, mu_init=1e-6,
                                             warm_start_bound_push=1e-9, warm_start_mult_bound_push=1e-9))
    warm = warm_planner.plan(robot_instance, warm_start=cold)
    assert warm.status is SolveStatus.SOLVED
    assert warm.iterations < cold.iterations / 2
    np.testing.assert_allclose(warm.states, cold.states, atol=1e-5)


def test_driving_lane_following_is_feasible(driving_instance):
    plan = make_planner("ipopt").plan(driving_instance)
    assert plan.status is SolveStatus.SOLVED
    assert max(plan.violations.values()) <= 1e-6
    assert plan.states[-1, 3] > 8.0  # accelerates to the 8.33 m/s limit


def test_driving_stops_before_a_red_light_stop_line(driving_world):
    left, right = straight_lane()
    stop_line = [[20.0, -2.0], [20.0, 2.0]]  # first point on the driver's right
    instance = driving_world.instance([0, 0, 0, 8.0], left, right, stop_line=stop_line, previous_control=[0, 0])
    plan = make_planner("ipopt").plan(instance)
    assert plan.status is SolveStatus.SOLVED
    footprint = driving_world.footprint
    front_x = plan.states[:, 0] + footprint.offsets[-1] * np.cos(plan.states[:, 2])
    assert np.all(front_x <= 20.0 - footprint.radius + 1e-6)
    # The last planned state can still stop before the line at the 8 m/s^2 braking limit.
    assert front_x[-1] + plan.states[-1, 3] ** 2 / 16.0 <= 20.0 - footprint.radius + 1e-6


def test_wrong_lane_start_hard_is_infeasible_soft_recovers(wrong_lane_instance, driving_world):
    hard = make_planner("ipopt").plan(wrong_lane_instance)
    assert hard.status is SolveStatus.INFEASIBLE
    soft = make_planner("ipopt-soft").plan(wrong_lane_instance)
    assert soft.status is SolveStatus.SOLVED
    assert soft.diagnostics["slack_max"]["lane_corridor"] > 1.0
    assert soft.violations["dynamics"] <= 1e-8
    assert soft.violations["control_bounds"] <= 1e-6  # actuator limits stay hard
    nlp = driving_world.nlp()
    y = nlp.variables.join(soft.states, soft.controls, NUMPY)
    corridor = nlp.group_values(y, wrong_lane_instance.parameter_vector)["lane_corridor"]
    per_step = np.maximum(corridor.reshape(driving_world.horizon, -1), 0).max(axis=1)  # k = 1..H
    assert per_step[0] > 2.0  # no control takes the car off the wrong lane in one step
    assert per_step[-1] <= 1e-6  # back inside the corridor by the end of the horizon
    # The car heads straight back: its centre approaches the lane centre until it is inside the
    # band the circles allow (|y| <= 2 - r), then stays there. (The rear circles may swing out for
    # a step while it turns, so the per-step maximum need not shrink monotonically.)
    band = 2.0 - driving_world.footprint.radius
    lateral = soft.states[:, 1]
    arrival = int(np.argmax(np.abs(lateral) <= band))
    assert arrival > 0 and np.all(np.diff(lateral[: arrival + 1]) < 0)
    assert np.all(np.abs(lateral[arrival:]) <= band)


def test_soft_equals_hard_on_a_feasible_problem(robot_instance):
    hard = make_planner("ipopt").plan(robot_instance)
    soft = make_planner("ipopt-soft", soft=SoftConstraints(weights={"obstacles": 1e4})).plan(robot_instance)
    assert soft.status is SolveStatus.SOLVED
    np.testing.assert_allclose(soft.states, hard.states, atol=1e-5)
    assert max(soft.diagnostics["slack_max"].values()) <= 1e-6


def test_invalid_soft_weight_is_rejected():
    with pytest.raises(ValueError, match="obstacles"):
        IpoptPlanner(soft=SoftConstraints(weights={"obstacles": -1.0})).plan(
            RobotWorld().instance([0, 0, 0], [1, 0], [[3, 0, 1]]))
