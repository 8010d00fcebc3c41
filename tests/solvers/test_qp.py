"""The linearised QP safety layer against IPOPT on the same problems."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from dcil_opt import NUMPY, Plan, SolveStatus
from dcil_opt.worlds import WORLDS
from solvers import QpOptions, QpSafetyLayer, make_planner
from solvers.qp import _product
from solvers.qp_backends import OsqpQp, SparseAssembly, condensing_layout, jacobian_pattern


def perturbed(plan: Plan, scale: float, seed: int = 0) -> Plan:
    rng = np.random.default_rng(seed)
    return Plan(plan.states + scale * rng.normal(size=plan.states.shape),
                plan.controls + scale * rng.normal(size=plan.controls.shape), SolveStatus.SOLVED)


def exact_projection(instance, target: np.ndarray) -> np.ndarray:
    """min ||y - target||^2 under the nonlinear h, g, solved by IPOPT (what the QP approximates)."""
    nlp = instance.world.nlp()
    y, p, _, h, g = nlp.symbolic(ca.SX)
    solver = ca.nlpsol("projection", "ipopt", {"x": y, "p": p, "f": ca.sumsqr(y - target), "g": ca.vertcat(h, g)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12})
    solution = solver(x0=target, p=instance.parameter_vector, lbg=np.r_[np.zeros(nlp.n_h), -np.inf * np.ones(nlp.n_g)],
                      ubg=np.zeros(nlp.n_h + nlp.n_g))
    assert solver.stats()["success"]
    return np.asarray(solution["x"]).ravel()


@pytest.mark.parametrize("fixture", ["robot_instance", "driving_instance"])
def test_qp_is_within_linearisation_error_of_ipopt(fixture, request):
    instance = request.getfixturevalue(fixture)
    nlp = instance.world.nlp()
    optimum = make_planner("ipopt").plan(instance)
    y_star = nlp.variables.join(optimum.states, optimum.controls, NUMPY)
    for scale in (1e-2, 1e-3):
        start = perturbed(optimum, scale)
        y_hat = nlp.variables.join(start.states, start.controls, NUMPY)
        start_violation = max(nlp.violations(y_hat, instance.parameter_vector).values())
        plan = QpSafetyLayer().plan(instance, start)
        assert plan.status is SolveStatus.SOLVED
        y_qp = nlp.variables.join(plan.states, plan.controls, NUMPY)
        # Feasible up to the second-order remainder of the linearisation ...
        assert max(plan.violations.values()) <= 50 * scale**2 < start_violation
        # ... and, as a projection of a point near the feasible y*, within twice the distance.
        assert np.linalg.norm(y_qp - y_star) <= 2 * np.linalg.norm(y_hat - y_star) + 50 * scale**2


def test_sqp_rounds_converge_to_the_exact_projection(robot_instance):
    nlp = robot_instance.world.nlp()
    optimum = make_planner("ipopt").plan(robot_instance)
    start = perturbed(optimum, 3e-2, seed=1)
    y_hat = nlp.variables.join(start.states, start.controls, NUMPY)
    reference = exact_projection(robot_instance, y_hat)
    one = QpSafetyLayer().plan(robot_instance, start)
    five = QpSafetyLayer(QpOptions(sqp_iterations=5)).plan(robot_instance, start)
    error_one = np.abs(nlp.variables.join(one.states, one.controls, NUMPY) - reference).max()
    error_five = np.abs(nlp.variables.join(five.states, five.controls, NUMPY) - reference).max()
    assert five.status is SolveStatus.SOLVED and len(five.diagnostics["qp_statuses"]) == 5
    assert error_five <= 1e-6 < error_one
    assert max(five.violations.values()) <= 1e-8


def test_qp_reports_an_infeasible_linearisation(wrong_lane_instance):
    for backend, message in (("osqp", "primal infeasible"), ("daqp", "daqp exit flag -1"), ("cvxpy", "infeasible")):
        plan = QpSafetyLayer(QpOptions(backend=backend)).plan(wrong_lane_instance)
        assert plan.status is SolveStatus.INFEASIBLE
        assert plan.diagnostics["qp_statuses"] == [message]
    np.testing.assert_allclose(plan.states[0], wrong_lane_instance.initial_state)


def test_qp_without_warm_start_corrects_the_held_control_rollout(robot_instance):
    """Holding 0.5 m/s drives into the obstacle (0.4 m short of clearance); one QP removes most of it."""
    nlp = robot_instance.world.nlp()
    from solvers.base import default_guess

    before = max(nlp.violations(default_guess(nlp, robot_instance), robot_instance.parameter_vector).values())
    plan = make_planner("qp").plan(robot_instance)
    assert plan.status is SolveStatus.SOLVED
    assert before > 0.3 and max(plan.violations.values()) <= before / 100


def test_warm_start_of_the_wrong_shape_is_a_clear_error(robot_instance):
    bad = Plan(np.zeros((3, 3)), np.zeros((2, 2)), SolveStatus.SOLVED)
    with pytest.raises(ValueError, match="warm start has states"):
        QpSafetyLayer().plan(robot_instance, bad)


def test_a_non_finite_plan_is_a_status_not_an_exception(robot_instance):
    nan_plan = Plan(np.full((11, 3), np.nan), np.zeros((10, 2)), SolveStatus.SOLVED)
    plan = QpSafetyLayer().plan(robot_instance, nan_plan)
    assert plan.status is SolveStatus.NUMERICAL_ERROR
    assert plan.diagnostics["qp_statuses"] == ["non-finite plan to correct"]


@pytest.mark.parametrize("fixture", ["robot_instance", "driving_instance"])
def test_the_layers_non_zeros_reproduce_the_dense_jacobians(fixture, request):
    """The QP's data are CasADi's structural non-zeros; their order must be the pattern's, and OSQP's
    stacked CSC matrix must hold each at its place."""
    instance = request.getfixturevalue(fixture)
    nlp = instance.world.nlp()
    rng = np.random.default_rng(3)
    point, p = rng.normal(size=nlp.n_y), instance.parameter_vector
    dense_blocks, value_blocks = [], []
    for function, rows in ((nlp.casadi.jacobian_equalities, nlp.n_h), (nlp.casadi.jacobian_inequalities, nlp.n_g)):
        pattern = jacobian_pattern(function)
        values = np.asarray(function(point, p).nonzeros())
        dense = np.asarray(function(point, p))
        rebuilt = np.zeros_like(dense)
        rebuilt[pattern] = values
        np.testing.assert_array_equal(rebuilt, dense)
        direction = rng.normal(size=nlp.n_y)
        np.testing.assert_allclose(_product(pattern, values, direction, rows), dense @ direction, rtol=1e-12, atol=1e-12)
        dense_blocks.append(dense)
        value_blocks.append(values)
    stacked = OsqpQp(nlp).constraints.matrix(np.concatenate(value_blocks))
    np.testing.assert_array_equal(stacked.toarray(), np.vstack(dense_blocks))


def test_a_sparse_assembly_adds_values_that_share_a_place():
    assembly = SparseAssembly.of(np.array([2, 0, 2, 1]), np.array([1, 0, 1, 2]), (3, 3))
    np.testing.assert_array_equal(assembly.matrix(np.array([1.0, 2.0, 3.0, 4.0])).toarray(),
                                  [[2.0, 0.0, 0.0], [0.0, 0.0, 4.0], [0.0, 4.0, 0.0]])


@pytest.mark.parametrize("backend", ["osqp", "daqp"])
@pytest.mark.parametrize("fixture", ["robot_instance", "driving_instance"])
def test_a_direct_backend_equals_the_cvxpy_reference(fixture, backend, request):
    """The same plans to <= 1e-6 over a sequence of calls on one structure (set up, then updated in
    place), from plans of different distances to the feasible set."""
    instance = request.getfixturevalue(fixture)
    nlp = instance.world.nlp()
    optimum = make_planner("ipopt").plan(instance)
    direct, reference = QpSafetyLayer(QpOptions(backend=backend)), QpSafetyLayer(QpOptions(backend="cvxpy"))
    for seed, scale in enumerate((1e-1, 1e-2, 3e-2, 1e-3)):
        start = perturbed(optimum, scale, seed=seed)
        a, b = direct.plan(instance, start), reference.plan(instance, start)
        assert a.status is b.status is SolveStatus.SOLVED
        y_a = nlp.variables.join(a.states, a.controls, NUMPY)
        y_b = nlp.variables.join(b.states, b.controls, NUMPY)
        assert np.abs(y_a - y_b).max() <= 1e-6
        assert a.diagnostics["solver_time_s"] > 0


def test_osqp_own_time_counts_its_setup_only_on_the_call_that_set_it_up():
    # OSQP keeps reporting the first setup's time in every later result's info.
    from types import SimpleNamespace

    from solvers.qp_backends import _own_time

    info = SimpleNamespace(setup_time=3.0, update_time=0.5, solve_time=0.25, polish_time=0.125)
    assert _own_time(info, set_up=True) == 3.375
    assert _own_time(info, set_up=False) == 0.875


def test_daqp_counts_its_iterations_and_its_cap_binds(robot_instance):
    """DAQP's condensed QP reports its active-set iterations (16 on this plan, whose constraints
    it pushes across); capped at them the solve is a MAX_ITER status that reports the cap, capped
    one above them it is the uncapped answer (the budget study's knob)."""
    instance = robot_instance
    start = perturbed(make_planner("ipopt").plan(instance), 1e-1, seed=5)
    free = QpSafetyLayer(QpOptions(backend="daqp")).plan(instance, start)
    assert free.status is SolveStatus.SOLVED and free.iterations >= 5
    capped = QpSafetyLayer(QpOptions(backend="daqp", max_iter=free.iterations)).plan(instance, start)
    assert capped.status is SolveStatus.MAX_ITER and capped.diagnostics["qp_statuses"] == ["daqp exit flag -4"]
    assert capped.iterations == free.iterations
    enough = QpSafetyLayer(QpOptions(backend="daqp", max_iter=free.iterations + 1)).plan(instance, start)
    np.testing.assert_array_equal(enough.controls, free.controls)


def test_daqp_condenses_every_worlds_nlp():
    """The condensing needs h to be the initial state and the dynamics, lower triangular in the
    states: every world's NLP is; rows in another order are refused."""
    for world in WORLDS.values():
        nlp = world().nlp()
        pattern = jacobian_pattern(nlp.casadi.jacobian_equalities)
        states, controls = condensing_layout(nlp, pattern)
        assert sorted(np.r_[states, controls]) == list(range(nlp.n_y))
        with pytest.raises(ValueError, match="not lower triangular"):
            condensing_layout(nlp, (nlp.n_h - 1 - pattern[0], pattern[1]))
        rows, columns = pattern
        first_row = rows == 0  # x_0's first component: its row holds only its own state
        with pytest.raises(ValueError, match="no entry for some row's own state"):
            condensing_layout(nlp, (rows[~first_row], columns[~first_row]))
        more_rows = SimpleNamespace(n_y=nlp.n_y, n_h=nlp.n_h + 1, variables=nlp.variables)
        with pytest.raises(ValueError, match="equality rows for"):
            condensing_layout(more_rows, pattern)
