"""The QP safety layer's linearised QP, solved by OSQP or DAQP directly or through cvxpy (the reference).

Each solves, for the data of one linearisation,

    min_y ||y||^2 - 2 y_hat'y   s.t.   J_h y + offset_h = 0,   J_g y + offset_g <= 0

(||y - y_hat||^2 less a constant) with the Jacobians' structural non-zeros in CasADi's order.

- :class:`OsqpQp` sets OSQP up once per structure, with A = [J_h; J_g] in CSC form whose pattern
  is fixed, and later only updates its values, q and the bounds in place: OSQP's own work is what
  a call costs.
- :class:`DaqpQp` condenses the same QP onto the controls (the linearised dynamics give the
  states) and hands it to DAQP, a dual active-set method: it ends on an active set and solves it
  exactly, so it needs no polishing.
- :class:`CvxpyQp` is a DPP cvxpy problem with the same data as parameters; cvxpy's per-call
  canonicalisation costs several times OSQP's own time. It is kept to check the direct ones against.
"""

from __future__ import annotations

import time
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg import solve_triangular
from threadpoolctl import ThreadpoolController

from dcil_opt import SolveStatus, TrajectoryNLP


@dataclass(frozen=True)
class QpData:
    """One linearisation: the target y_hat and the linear constraints' non-zeros and offsets."""

    target: np.ndarray
    jac_h: np.ndarray
    offset_h: np.ndarray
    jac_g: np.ndarray
    offset_g: np.ndarray


@dataclass(frozen=True)
class QpSettings:
    eps_abs: float
    eps_rel: float
    max_iter: int
    time_limit_s: float
    polish: bool


@dataclass(frozen=True)
class QpAnswer:
    status: SolveStatus
    message: str
    y: np.ndarray | None  # None unless the status is a success
    iterations: int
    solve_time_s: float  # the backend's own, s: OSQP's setup or update and solve; DAQP's condensing and solve


def jacobian_pattern(function) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a CasADi Jacobian's structural non-zeros, in the order of ``nonzeros()``."""
    rows, columns = function.sparsity_out(0).get_triplet()
    return np.asarray(rows, int), np.asarray(columns, int)


@dataclass(frozen=True)
class SparseAssembly:
    """A CSC matrix of fixed pattern whose non-zeros are sums of a value vector's entries: entry j of
    the values sits at (rows[j], columns[j]); entries at the same place add up."""

    template: sp.csc_matrix  # the pattern (its data unused)
    summation: sp.csr_matrix  # (non-zeros, values): CSC data = summation @ values

    @classmethod
    def of(cls, rows: np.ndarray, columns: np.ndarray, shape: tuple[int, int]) -> "SparseAssembly":
        rows, columns = np.asarray(rows, int), np.asarray(columns, int)
        template = sp.csc_matrix((np.ones(len(rows)), (rows, columns)), shape=shape)
        template.sum_duplicates()
        template.sort_indices()
        # Where each value lands in the CSC data: its column's slice of indices, searched for its row.
        position = np.array([template.indptr[c] + np.searchsorted(template.indices[template.indptr[c]:template.indptr[c + 1]], r)
                             for r, c in zip(rows, columns)], dtype=int)
        summation = sp.csr_matrix((np.ones(len(rows)), (position, np.arange(len(rows)))),
                                  shape=(template.nnz, len(rows)))
        return cls(template, summation)

    def data(self, values: np.ndarray) -> np.ndarray:
        """The CSC data of the matrix with these values."""
        return self.summation @ values

    def matrix(self, values: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((self.data(values), self.template.indices, self.template.indptr), shape=self.template.shape)


class LinearisedQp(ABC):
    """The QP of one NLP structure; :meth:`solve` takes the data of each linearisation."""

    def __init__(self, nlp: TrajectoryNLP):
        self.n_y, self.n_h, self.n_g = nlp.n_y, nlp.n_h, nlp.n_g
        self.pattern_h = jacobian_pattern(nlp.casadi.jacobian_equalities)
        self.pattern_g = jacobian_pattern(nlp.casadi.jacobian_inequalities)

    @abstractmethod
    def solve(self, data: QpData, settings: QpSettings) -> QpAnswer:
        """Solve with ``data``; a backend may start from this structure's previous answer (OSQP and
        cvxpy do; DAQP solves each call from scratch)."""


OSQP_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: SolveStatus.SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: SolveStatus.SOLVED_INACCURATE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: SolveStatus.INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: SolveStatus.INFEASIBLE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: SolveStatus.MAX_ITER,
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: SolveStatus.TIME_LIMIT,
}


class OsqpQp(LinearisedQp):
    """OSQP called directly on A = [J_h; J_g] (one sparse matrix, lower <= A y <= upper): set up on
    the first call, values updated in place afterwards."""

    def __init__(self, nlp: TrajectoryNLP):
        super().__init__(nlp)
        self.constraints = SparseAssembly.of(np.concatenate([self.pattern_h[0], self.pattern_g[0] + self.n_h]),
                                             np.concatenate([self.pattern_h[1], self.pattern_g[1]]),
                                             (self.n_h + self.n_g, self.n_y))
        self._lower_g = np.full(self.n_g, -np.inf)
        self._solver: osqp.OSQP | None = None
        self._setup_key: QpSettings | None = None  # the settings it was set up with, but the time limit

    def solve(self, data: QpData, settings: QpSettings) -> QpAnswer:
        values = np.concatenate([data.jac_h, data.jac_g])
        q = -2.0 * data.target
        lower = np.concatenate([-data.offset_h, self._lower_g])
        upper = np.concatenate([-data.offset_h, -data.offset_g])
        # A call's time limit is what remains of its caller's deadline: updated, not a reason to set up anew.
        setup_key = replace(settings, time_limit_s=0.0)
        set_up = self._solver is None or setup_key != self._setup_key
        if set_up:
            a = self.constraints.matrix(values)
            self._solver = osqp.OSQP()
            self._solver.setup(sp.identity(self.n_y, format="csc") * 2.0, q, a, lower, upper, verbose=False,
                               eps_abs=settings.eps_abs, eps_rel=settings.eps_rel, max_iter=settings.max_iter,
                               time_limit=settings.time_limit_s, polishing=settings.polish, warm_starting=True)
            self._setup_key = setup_key
        else:
            self._solver.update(q=q, l=lower, u=upper, Ax=self.constraints.data(values))
            self._solver.update_settings(time_limit=settings.time_limit_s)
        result = self._solver.solve(raise_error=False)
        iterations, own_time = result.info.iter, _own_time(result.info, set_up)
        if settings.polish and result.info.status_polish != 1 and result.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
            # Polishing guessed the active set wrong (ADMM stopped early): go on from here at a
            # hundredth of the tolerance, so the answer is as exact as a polished one.
            self._solver.update_settings(eps_abs=settings.eps_abs / 100, eps_rel=settings.eps_rel / 100)
            result = self._solver.solve(raise_error=False)
            self._solver.update_settings(eps_abs=settings.eps_abs, eps_rel=settings.eps_rel)
            iterations, own_time = iterations + result.info.iter, own_time + _own_time(result.info, False)
        info = result.info
        status = OSQP_STATUS.get(osqp.SolverStatus(info.status_val), SolveStatus.NUMERICAL_ERROR)
        y = np.array(result.x, float) if status.is_success else None
        return QpAnswer(status, str(info.status), y, int(iterations), own_time)


def _own_time(info: Any, set_up: bool) -> float:
    """OSQP's own seconds of one solve: its setup (only when it was set up for it; OSQP keeps
    reporting the first setup's time after every update) or its update, then solve and polish."""
    return float((info.setup_time if set_up else info.update_time) + info.solve_time + info.polish_time)


# DAQP's exit flags (daqp.dev): 1 optimal, 2 optimal with soft constraints relaxed (none here),
# -1 infeasible, -4 iteration limit, -7 time limit; the others (cycling, unbounded, non-convex, a singular active
# set) are numerical failures.
DAQP_STATUS = {1: SolveStatus.SOLVED, 2: SolveStatus.SOLVED, -1: SolveStatus.INFEASIBLE, -4: SolveStatus.MAX_ITER,
               -7: SolveStatus.TIME_LIMIT}
DAQP_INFINITY = 1e30  # DAQP's "no bound"


@lru_cache(maxsize=1)
def _blas_threads() -> ThreadpoolController:
    return ThreadpoolController()


def condensing_layout(nlp: TrajectoryNLP, pattern_h: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The positions in y of the states, in the order of h's rows, and of the controls. Raises
    ``ValueError`` unless h has one row per state and its Jacobian ``pattern_h`` is lower triangular
    in the states (what :class:`DaqpQp`'s triangular solve needs)."""
    states, controls = (np.asarray(part, float).ravel().astype(int)
                        for part in nlp.variables.split(np.arange(nlp.n_y, dtype=float)))
    if len(states) != nlp.n_h:
        raise ValueError(f"DaqpQp: {nlp.n_h} equality rows for {len(states)} states; the condensing needs h to be "
                         "the initial state and the dynamics")
    position = np.full(nlp.n_y, -1)
    position[states] = np.arange(len(states))
    rows, columns = pattern_h
    on_states = position[columns] >= 0
    if np.any(position[columns[on_states]] > rows[on_states]):
        raise ValueError("DaqpQp: h's Jacobian in the states is not lower triangular in the states' order")
    diagonal = set(zip(rows[on_states].tolist(), position[columns[on_states]].tolist()))
    if any((i, i) not in diagonal for i in range(len(states))):
        raise ValueError("DaqpQp: h's Jacobian has no entry for some row's own state")
    return states, controls


class DaqpQp(LinearisedQp):
    """DAQP, a dual active-set method, called directly on the QP condensed onto the controls.

    The linearised h (the initial state, then x_{k+1} - f(x_k, u_k)) gives the states from the
    controls, x = M u + m: its block in the states is lower triangular (row i holds state i and
    the ones before it), so M and m come from one triangular solve. What is left is a dense QP in
    the H n_u controls with the inequality rows alone, min ||M u + m - x_hat||^2 + ||u - u_hat||^2
    s.t. J_g (x(u), u) + offset_g <= 0: the same optimum as the stacked QP (tested against cvxpy),
    without the n_h equalities that an active-set method would add one per iteration. The stacked
    QP through CasADi's ``conic`` took 0.80 ms per driving solve (about 0.3 of it converting the
    inputs); condensed and handed to DAQP's own Python interface, 0.38 ms (docs/performance.md). Of
    :class:`QpSettings` it takes the iteration and time limits: an active-set method ends on an
    exact solution of its active set (no tolerances to loosen, nothing to polish). DAQP counts its
    last optimality check as an iteration: a solve that took k iterations needs a cap of k + 1. A
    call's own time is the condensing and DAQP's."""

    def __init__(self, nlp: TrajectoryNLP):
        super().__init__(nlp)
        self._states, self._controls = condensing_layout(nlp, self.pattern_h)
        self._lower = np.full(self.n_g, -DAQP_INFINITY)
        self._sense = np.zeros(self.n_g, dtype=np.intc)
        self._identity = np.eye(len(self._controls))

    def solve(self, data: QpData, settings: QpSettings) -> QpAnswer:
        # The condensing's products are small (301 x 84 by 84 x 40 in driving). On two BLAS threads,
        # woken after a network's forward pass, they took 8 ms of what is a 0.4 ms solve on one.
        with _blas_threads().limit(limits=1, user_api="blas"):
            return self._solve(data, settings)

    def _solve(self, data: QpData, settings: QpSettings) -> QpAnswer:
        started = time.perf_counter()
        states, controls = self._states, self._controls
        jac_h = np.zeros((self.n_h, self.n_y))
        jac_h[self.pattern_h] = data.jac_h
        jac_g = np.zeros((self.n_g, self.n_y))
        jac_g[self.pattern_g] = data.jac_g
        jac_hx = jac_h[:, states]
        if not np.all(np.abs(np.diag(jac_hx)) > 1e-12):
            return QpAnswer(SolveStatus.NUMERICAL_ERROR, "singular dynamics linearisation", None, 0,
                            time.perf_counter() - started)
        n_u = len(controls)
        solved = solve_triangular(jac_hx, np.column_stack([jac_h[:, controls], data.offset_h]), lower=True,
                                  check_finite=False)
        sensitivity, offset = -solved[:, :n_u], -solved[:, n_u]  # x = sensitivity @ u + offset
        hessian = 2.0 * (sensitivity.T @ sensitivity + self._identity)
        gradient = 2.0 * (sensitivity.T @ (offset - data.target[states]) - data.target[controls])
        jac_gx = jac_g[:, states]
        rows = jac_gx @ sensitivity + jac_g[:, controls]
        upper = -(jac_gx @ offset + data.offset_g)
        u, _, flag, info = daqp.solve(hessian, gradient, rows, upper, self._lower, self._sense,
                                      iter_limit=settings.max_iter, time_limit=settings.time_limit_s)
        status = DAQP_STATUS.get(int(flag), SolveStatus.NUMERICAL_ERROR)
        y = None
        if status.is_success:
            y = np.empty(self.n_y)
            y[controls] = u
            y[states] = sensitivity @ u + offset
        return QpAnswer(status, f"daqp exit flag {int(flag)}", y, int(info["iterations"]), time.perf_counter() - started)


class CvxpyQp(LinearisedQp):
    """The same QP as a DPP cvxpy problem (only the Jacobians' non-zeros are parameters)."""

    def __init__(self, nlp: TrajectoryNLP):
        super().__init__(nlp)
        import cvxpy as cp  # imported on use: only this reference path needs cvxpy

        self._cp = cp
        self.y = cp.Variable(self.n_y, name="y")
        self.target = cp.Parameter(self.n_y, name="y_hat")
        self.values_h, self.values_g = cp.Parameter(len(self.pattern_h[0])), cp.Parameter(len(self.pattern_g[0]))
        self.offset_h, self.offset_g = cp.Parameter(self.n_h), cp.Parameter(self.n_g)
        self.problem = cp.Problem(
            cp.Minimize(cp.sum_squares(self.y) - 2 * self.target @ self.y),
            [self._times(self.values_h, self.pattern_h, self.n_h) + self.offset_h == 0,
             self._times(self.values_g, self.pattern_g, self.n_g) + self.offset_g <= 0],
        )

    def _times(self, values, pattern: tuple[np.ndarray, np.ndarray], n_rows: int):
        """J @ y as a DPP expression: the parameter multiplies y elementwise, a constant sums rows."""
        rows, columns = pattern
        summation = sp.csr_matrix((np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(n_rows, len(rows)))
        return summation @ self._cp.multiply(values, self.y[columns])

    def solve(self, data: QpData, settings: QpSettings) -> QpAnswer:
        cp = self._cp
        self.target.value = data.target
        self.values_h.value, self.offset_h.value = data.jac_h, data.offset_h
        self.values_g.value, self.offset_g.value = data.jac_g, data.offset_g
        try:
            with warnings.catch_warnings():
                # cvxpy warns on inaccurate solutions; here that is the SOLVED_INACCURATE status.
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.OSQP, warm_start=True, eps_abs=settings.eps_abs,
                                   eps_rel=settings.eps_rel, max_iter=settings.max_iter,
                                   time_limit=settings.time_limit_s, polishing=settings.polish)
        except cp.error.SolverError as error:
            return QpAnswer(SolveStatus.NUMERICAL_ERROR, f"solver error: {error}", None, 0, 0.0)
        statuses = {cp.OPTIMAL: SolveStatus.SOLVED, cp.OPTIMAL_INACCURATE: SolveStatus.SOLVED_INACCURATE,
                    cp.INFEASIBLE: SolveStatus.INFEASIBLE, cp.INFEASIBLE_INACCURATE: SolveStatus.INFEASIBLE,
                    cp.USER_LIMIT: SolveStatus.MAX_ITER}
        status = statuses.get(self.problem.status, SolveStatus.NUMERICAL_ERROR)
        stats = self.problem.solver_stats
        y = np.asarray(self.y.value, float) if status.is_success else None
        return QpAnswer(status, str(self.problem.status), y, int(stats.num_iters or 0) if stats else 0,
                        float(stats.solve_time or 0.0) if stats else 0.0)


QP_BACKENDS: dict[str, type[LinearisedQp]] = {"osqp": OsqpQp, "daqp": DaqpQp, "cvxpy": CvxpyQp}
