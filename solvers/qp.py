"""Linearised QP safety layer: project a plan onto the linearised feasible set with OSQP.

Given a plan y_hat (a learned planner's output, the warm start), solve

    min_y ||y - y_hat||^2   s.t.   h(y_l) + J_h(y_l) (y - y_l) = 0,   g(y_l) + J_g(y_l) (y - y_l) <= 0

around the linearisation point y_l = y_hat; ``sqp_iterations > 1`` re-linearises around the last
answer (the objective stays the distance to y_hat). The cvxpy problem is built once per
structure with parameters (DPP), so each call only refreshes numbers. Two choices keep OSQP's
problem small: only the Jacobians' structural non-zeros are parameters, and the objective is
written as ||y||^2 - 2 y_hat'y (sum_squares(y - y_hat) would add n_y variables and equalities,
which took OSQP ~10x the iterations on robot plans).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import osqp
import scipy.sparse as sp

from dcil_opt import Plan, ProblemInstance, SolveStatus, TrajectoryNLP, World

from . import deadline
from .base import PlannerBase, default_guess, group_violations, plan_vector

# OSQP 1.0 renamed "polish" to "polishing".
POLISH_OPTION = "polishing" if int(osqp.__version__.split(".")[0]) >= 1 else "polish"

# Linearisations with entries beyond this are a numerical error: far from any meaningful geometry
# (metres, seconds) and near OSQP's own "infinity" (1e30).
DATA_LIMIT = 1e15

CVXPY_STATUS: dict[str, SolveStatus] = {
    cp.OPTIMAL: SolveStatus.SOLVED,
    cp.OPTIMAL_INACCURATE: SolveStatus.SOLVED_INACCURATE,
    cp.INFEASIBLE: SolveStatus.INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: SolveStatus.INFEASIBLE,
    cp.USER_LIMIT: SolveStatus.MAX_ITER,
}


@dataclass(frozen=True)
class QpOptions:
    """OSQP settings and the number of linearise-and-solve rounds."""

    sqp_iterations: int = 1
    # With polishing OSQP returns the exact active-set solution; tighter tolerances only make
    # it stall on the degenerate problems a plan sitting on its constraints gives.
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 20000
    time_limit_s: float = 5.0
    polish: bool = True

    def __post_init__(self) -> None:
        if self.sqp_iterations < 1:
            raise ValueError(f"QpOptions.sqp_iterations must be >= 1, got {self.sqp_iterations}")


@dataclass
class _SparseJacobian:
    """A Jacobian as a cvxpy parameter holding its structural non-zeros (CasADi's pattern)."""

    rows: np.ndarray
    columns: np.ndarray
    values: cp.Parameter

    @classmethod
    def of(cls, function) -> "_SparseJacobian":
        rows, columns = function.sparsity_out(0).get_triplet()
        return cls(np.asarray(rows, int), np.asarray(columns, int), cp.Parameter(len(rows)))

    def times(self, y: cp.Variable, n_rows: int) -> cp.Expression:
        """J @ y as a DPP expression: the parameter multiplies y elementwise, a constant sums rows."""
        summation = sp.csr_matrix((np.ones(len(self.rows)), (self.rows, np.arange(len(self.rows)))),
                                  shape=(n_rows, len(self.rows)))
        return summation @ cp.multiply(self.values, y[self.columns])

    def product(self, values: np.ndarray, point: np.ndarray, n_rows: int) -> np.ndarray:
        """J(values) @ point in NumPy."""
        return np.bincount(self.rows, weights=values * point[self.columns], minlength=n_rows)


@dataclass
class _LinearisedProblem:
    problem: cp.Problem
    y: cp.Variable
    target: cp.Parameter
    jac_h: _SparseJacobian
    offset_h: cp.Parameter
    jac_g: _SparseJacobian
    offset_g: cp.Parameter


def _build(nlp: TrajectoryNLP) -> _LinearisedProblem:
    y = cp.Variable(nlp.n_y, name="y")
    target = cp.Parameter(nlp.n_y, name="y_hat")
    jac_h = _SparseJacobian.of(nlp.casadi.jacobian_equalities)
    jac_g = _SparseJacobian.of(nlp.casadi.jacobian_inequalities)
    offset_h = cp.Parameter(nlp.n_h, name="offset_h")
    offset_g = cp.Parameter(nlp.n_g, name="offset_g")
    problem = cp.Problem(
        cp.Minimize(cp.sum_squares(y) - 2 * target @ y),  # ||y - y_hat||^2 less a constant
        [jac_h.times(y, nlp.n_h) + offset_h == 0, jac_g.times(y, nlp.n_g) + offset_g <= 0],
    )
    return _LinearisedProblem(problem, y, target, jac_h, offset_h, jac_g, offset_g)


class QpSafetyLayer(PlannerBase):
    """Corrects the warm-start plan (or, without one, the held-previous-control roll-out)."""

    name = "qp"

    def __init__(self, options: QpOptions | None = None):
        self.options = options or QpOptions()
        self._problems: dict[World, _LinearisedProblem] = {}

    def _problem(self, world: World) -> _LinearisedProblem:
        if world not in self._problems:
            self._problems[world] = _build(world.nlp())
        return self._problems[world]

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        nlp = instance.world.nlp()
        qp = self._problem(instance.world)
        p = instance.parameter_vector
        target = plan_vector(nlp, warm_start) if warm_start is not None else default_guess(nlp, instance)
        point, status, iterations, solver_time = target, SolveStatus.SOLVED, 0, 0.0
        rounds: list[str] = []
        if np.all(np.isfinite(target)):
            qp.target.value = target
        else:  # e.g. a diverged learned plan: nothing to linearise around
            status = SolveStatus.NUMERICAL_ERROR
            rounds.append("non-finite plan to correct")
        for _ in range(self.options.sqp_iterations if status.is_success else 0):
            if not self._linearise(nlp, qp, point, p):
                status = SolveStatus.NUMERICAL_ERROR
                rounds.append("non-finite or out-of-range linearisation")
                break
            status, message = self._solve(qp)
            rounds.append(message)
            stats = qp.problem.solver_stats
            iterations += int(stats.num_iters or 0) if stats is not None else 0
            solver_time += float(stats.solve_time or 0.0) if stats is not None else 0.0
            if not status.is_success:
                break
            point = np.asarray(qp.y.value, float)
        g = np.asarray(nlp.casadi.inequalities(point, p)).ravel()
        h = np.asarray(nlp.casadi.equalities(point, p)).ravel()
        diagnostics: dict[str, Any] = {"qp_statuses": rounds, "solver_time_s": solver_time}
        if not status.is_success:
            # The returned trajectory is the last accepted point (the input if no round succeeded).
            diagnostics["returned"] = "last accepted point"
        states, controls = nlp.variables.split(point)
        return Plan(
            states=states,
            controls=controls,
            status=status,
            iterations=iterations,
            objective=float(np.sum((point - target) ** 2)),
            violations=group_violations(nlp, g, h),
            diagnostics=diagnostics,
        )

    @staticmethod
    def _linearise(nlp: TrajectoryNLP, qp: _LinearisedProblem, point: np.ndarray, p: np.ndarray) -> bool:
        """Set the QP's data at ``point``; False (nothing set) when any of it is not finite or
        beyond ``DATA_LIMIT`` (OSQP treats |x| >= 1e30 as infinite, and on such bounds it
        rejects the problem printing to the process's stdout, which a caller's JSON must not get)."""
        functions = nlp.casadi
        jac_h = np.asarray(functions.jacobian_equalities(point, p).nonzeros())
        jac_g = np.asarray(functions.jacobian_inequalities(point, p).nonzeros())
        offset_h = np.asarray(functions.equalities(point, p)).ravel() - qp.jac_h.product(jac_h, point, nlp.n_h)
        offset_g = np.asarray(functions.inequalities(point, p)).ravel() - qp.jac_g.product(jac_g, point, nlp.n_g)
        if not all(np.all(np.isfinite(a)) and np.all(np.abs(a) < DATA_LIMIT) for a in (jac_h, jac_g, offset_h, offset_g)):
            return False
        qp.jac_h.values.value, qp.offset_h.value = jac_h, offset_h
        qp.jac_g.values.value, qp.offset_g.value = jac_g, offset_g
        return True

    def _solve(self, qp: _LinearisedProblem) -> tuple[SolveStatus, str]:
        options = self.options
        time_limit_s = min(options.time_limit_s, deadline.remaining_s())  # within a CLI call's limit
        if time_limit_s <= 0:
            return SolveStatus.TIME_LIMIT, "the wall-clock limit passed before the QP"
        try:
            with warnings.catch_warnings(), deadline.native_section():
                # cvxpy warns on inaccurate solutions; here that is the SOLVED_INACCURATE status.
                warnings.simplefilter("ignore", UserWarning)
                qp.problem.solve(
                    solver=cp.OSQP,
                    warm_start=True,
                    eps_abs=options.eps_abs,
                    eps_rel=options.eps_rel,
                    max_iter=options.max_iter,
                    time_limit=max(time_limit_s, 1e-3),
                    **{POLISH_OPTION: options.polish},
                )
        except cp.error.SolverError as error:
            return SolveStatus.NUMERICAL_ERROR, f"solver error: {error}"
        return CVXPY_STATUS.get(qp.problem.status, SolveStatus.NUMERICAL_ERROR), str(qp.problem.status)

