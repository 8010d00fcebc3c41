"""Linearised QP safety layer: project a plan onto the linearised feasible set with OSQP or DAQP.

Given a plan y_hat (a learned planner's output, the warm start), solve

    min_y ||y - y_hat||^2   s.t.   h(y_l) + J_h(y_l) (y - y_l) = 0,   g(y_l) + J_g(y_l) (y - y_l) <= 0

around the linearisation point y_l = y_hat; ``sqp_iterations > 1`` re-linearises around the last
answer (the objective stays the distance to y_hat). OSQP is called directly, set up once per
structure and updated in place; ``QpOptions.backend="daqp"`` (the studies') solves the same QP
condensed onto the controls with DAQP; ``"cvxpy"`` solves it through cvxpy, the reference both
direct paths are tested against (:mod:`solvers.qp_backends`). The objective is
written as ||y||^2 - 2 y_hat'y: sum_squares(y - y_hat) in cvxpy added n_y variables and
equalities, which took OSQP ~10x the iterations on robot plans.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from dcil_opt import Plan, ProblemInstance, SolveStatus, TrajectoryNLP, World

from . import deadline
from .base import NOT_RUN, PlannerBase, default_guess, plan_vector, register
from .qp_backends import QP_BACKENDS, LinearisedQp, QpAnswer, QpData, QpSettings

# Linearisations with entries beyond this are a numerical error: far from any meaningful geometry
# (metres, seconds) and near OSQP's own "infinity" (1e30).
DATA_LIMIT = 1e15


@dataclass(frozen=True)
class QpOptions:
    """OSQP settings, the number of linearise-and-solve rounds and the QP backend."""

    sqp_iterations: int = 1
    # With polishing OSQP returns the exact active-set solution; tighter tolerances only make
    # it stall on the degenerate problems a plan sitting on its constraints gives.
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 20000
    time_limit_s: float = 5.0
    polish: bool = True
    backend: str = "osqp"  # a key of solvers.qp_backends.QP_BACKENDS

    def __post_init__(self) -> None:
        if self.sqp_iterations < 1:
            raise ValueError(f"QpOptions.sqp_iterations must be >= 1, got {self.sqp_iterations}")
        if self.backend not in QP_BACKENDS:
            raise ValueError(f"QpOptions.backend must be one of {sorted(QP_BACKENDS)}, got {self.backend!r}")


def _product(pattern: tuple[np.ndarray, np.ndarray], values: np.ndarray, point: np.ndarray, n_rows: int) -> np.ndarray:
    """J @ point for J given by its structural non-zeros."""
    rows, columns = pattern
    return np.bincount(rows, weights=values * point[columns], minlength=n_rows)


class QpSafetyLayer(PlannerBase):
    """Corrects the warm-start plan (or, without one, the held-previous-control roll-out)."""

    name = "qp"

    def __init__(self, options: QpOptions | None = None):
        self.options = options or QpOptions()
        self._problems: dict[World, LinearisedQp] = {}

    def _problem(self, world: World) -> LinearisedQp:
        if world not in self._problems:
            self._problems[world] = QP_BACKENDS[self.options.backend](world.nlp())
        return self._problems[world]

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        nlp = instance.world.nlp()
        qp = self._problem(instance.world)
        p = instance.parameter_vector
        target = plan_vector(nlp, warm_start) if warm_start is not None else default_guess(nlp, instance)
        point, status, iterations, solver_time = target, SolveStatus.SOLVED, 0, 0.0
        rounds: list[str] = []
        if not np.all(np.isfinite(target)):  # e.g. a diverged learned plan: nothing to linearise around
            status = SolveStatus.NUMERICAL_ERROR
            rounds.append("non-finite plan to correct")
        for _ in range(self.options.sqp_iterations if status.is_success else 0):
            data = self._linearise(nlp, qp, target, point, p)
            if data is None:
                status = SolveStatus.NUMERICAL_ERROR
                rounds.append("non-finite or out-of-range linearisation")
                break
            answer = self._solve(qp, data)
            status = answer.status
            rounds.append(answer.message)
            iterations += answer.iterations
            solver_time += answer.solve_time_s
            if not status.is_success:
                break
            point = answer.y
        _, h, g = (np.asarray(value).ravel() for value in nlp.casadi.evaluation(point, p))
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
            violations=nlp.violations_of(g, h),
            diagnostics=diagnostics,
        )

    @staticmethod
    def _linearise(nlp: TrajectoryNLP, qp: LinearisedQp, target: np.ndarray, point: np.ndarray,
                   p: np.ndarray) -> QpData | None:
        """The QP's data at ``point``; None when any of it is not finite or beyond ``DATA_LIMIT``
        (OSQP treats |x| >= 1e30 as infinite, and on such bounds it rejects the problem printing to
        the process's stdout, which a caller's JSON must not get)."""
        h, g, jac_h, jac_g = nlp.casadi.linearisation(point, p)
        jac_h, jac_g = np.asarray(jac_h.nonzeros()), np.asarray(jac_g.nonzeros())
        offset_h = np.asarray(h).ravel() - _product(qp.pattern_h, jac_h, point, nlp.n_h)
        offset_g = np.asarray(g).ravel() - _product(qp.pattern_g, jac_g, point, nlp.n_g)
        if not all(np.all(np.isfinite(a)) and np.all(np.abs(a) < DATA_LIMIT) for a in (jac_h, jac_g, offset_h, offset_g)):
            return None
        return QpData(target, jac_h, offset_h, jac_g, offset_g)

    def _solve(self, qp: LinearisedQp, data: QpData) -> QpAnswer:
        options = self.options
        time_limit_s = min(options.time_limit_s, deadline.remaining_s())  # within a CLI call's limit
        if time_limit_s <= 0:
            return QpAnswer(SolveStatus.TIME_LIMIT, "the wall-clock limit passed before the QP", None, 0, 0.0)
        settings = QpSettings(options.eps_abs, options.eps_rel, options.max_iter, max(time_limit_s, 1e-3), options.polish)
        with deadline.native_section():
            return qp.solve(data, settings)


class SafetyLayeredPlanner(PlannerBase):
    """Another planner's plan projected by the QP safety layer (``qp`` with a model: the learned one).

    When the QP fails, the proposed plan is returned with status ``fallback`` and
    ``fallback_used``, as the hybrid does with IPOPT.
    """

    name = "qp"

    def __init__(self, proposer: PlannerBase, layer: QpSafetyLayer):
        self.proposer, self.layer = proposer, layer
        self.observation_spec = proposer.observation_spec

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        proposal = self.proposer.plan(instance)
        if not proposal.status.is_success:
            # Nothing to project: the model's failure, and no QP iteration (a correcting model's
            # steps are not the layer's iterations).
            return replace(proposal, iterations=0, diagnostics={**proposal.diagnostics, "qp_status": NOT_RUN,
                                                                "learned_method": self.proposer.name})
        corrected = self.layer.plan(instance, proposal)
        diagnostics = {**corrected.diagnostics, "learned_violations": dict(proposal.violations),
                       "learned_time_s": proposal.solve_time_s, "learned_method": self.proposer.name}
        if corrected.status.is_success:
            return replace(corrected, diagnostics=diagnostics)
        return replace(proposal, status=SolveStatus.FALLBACK, fallback_used=True, iterations=corrected.iterations,
                       diagnostics={**diagnostics, "qp_status": corrected.status.value})


@register("qp")
def _make_qp(options: QpOptions | None = None, model: str | Path | None = None,
             policy: Any = None) -> PlannerBase:
    """The linearised QP safety layer on the warm start, or, given a model (a checkpoint path or a
    loaded ``Policy``), on that model's plan (the studies use DKM's). Only the second loads torch."""
    layer = QpSafetyLayer(options)
    if model is None and policy is None:
        return layer
    from .learned import LearnedPlanner, load_checkpoint  # torch, only for a model

    if policy is None:
        policy, _, _ = load_checkpoint(model)
    return SafetyLayeredPlanner(LearnedPlanner(policy), layer)
