"""FATROP through CasADi ``nlpsol``: an interior-point method that exploits the optimal-control
structure (a Riccati recursion instead of a sparse factorisation of the whole KKT system).

It solves the same NLP as :mod:`solvers.ipopt`, rewritten stage by stage
(:func:`dcil_opt.stages.stagewise`), hard or with the same L1 slacks (:mod:`solvers.soft`), and
reports its plan, multipliers and violations in the NLP's own layout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import casadi as ca
import numpy as np

from dcil_opt import DualSolution, Plan, ProblemInstance, SolveStatus, TrajectoryNLP, World
from dcil_opt.stages import StagewiseNLP, stagewise

from . import deadline
from .base import default_guess, plan_vector, register
from .candidates import CandidateSolver
from .soft import SlackLayout, SoftConstraints

# FATROP's return codes (CasADi's ``return_status``): 0 converged, 1 stopped at max_iter; the
# others (restoration failed, NaN in an evaluation, ...) are read with the plan's violations.
FATROP_STATUS: dict[int, SolveStatus] = {0: SolveStatus.SOLVED, 1: SolveStatus.MAX_ITER}


def fatrop_iteration_limit(max_iter: int) -> int:
    """FATROP's own ``max_iter`` for at most ``max_iter`` (0, or 2 and more) iterations. Measured
    (CasADi 3.8's FATROP): a limit of N >= 1 stops after N + 1 iterations (as many Hessian
    evaluations), a limit of 0 after none; so N - 1 gives N, and exactly one cannot be asked for."""
    return max(max_iter - 1, 0)


@dataclass(frozen=True)
class FatropOptions:
    """FATROP settings (names as FATROP's; ``max_iter`` is the most iterations a solve takes, see
    :func:`fatrop_iteration_limit`). FATROP has no time limit of its own: a study bounds it by
    ``max_iter``, the CLI by its deadline (``stop_at_deadline``)."""

    max_iter: int = 500
    tol: float = 1e-8
    constr_viol_tol: float = 1e-8
    mu_init: float | None = None
    extra: tuple[tuple[str, Any], ...] = ()  # any other FATROP option, as (name, value) pairs
    stop_at_deadline: bool = False  # as IpoptOptions.stop_at_deadline
    corridor_candidates: int = 0  # as IpoptOptions.corridor_candidates

    def __post_init__(self) -> None:
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 0 \
                or self.max_iter == 1:
            raise ValueError("FatropOptions.max_iter must be 0 or an integer >= 2 (FATROP cannot stop after exactly "
                             f"one iteration), got {self.max_iter!r}")

    def casadi_options(self, stages: StagewiseNLP) -> dict[str, Any]:
        fatrop: dict[str, Any] = {"max_iter": fatrop_iteration_limit(self.max_iter), "tol": self.tol,
                                  "constr_viol_tol": self.constr_viol_tol, "print_level": 0}
        if self.mu_init is not None:
            fatrop["mu_init"] = self.mu_init
        fatrop.update(dict(self.extra))
        return {
            "fatrop": fatrop,
            "structure_detection": "auto",  # stages from the Jacobian's sparsity (z is stage-ordered)
            "equality": list(stages.equality),
            "expand": True,
            "print_time": False,
            "record_time": True,
            "error_on_fail": False,
            "calc_lam_p": False,
        }


@dataclass(frozen=True)
class _Program:
    """One compiled FATROP problem and the stage layout to read it back."""

    solver: ca.Function
    stages: StagewiseNLP
    slacks: SlackLayout
    callback: Any = None


def _compile(world: World, options: FatropOptions, soft: SoftConstraints | None) -> _Program:
    nlp = world.candidate_nlp(options.corridor_candidates)
    slacks = SlackLayout.of(nlp, soft)
    stages = stagewise(nlp, slacks.rows)
    objective = stages.objective
    if slacks.size:
        objective = objective + ca.dot(ca.DM(slacks.weights), stages.z[stages.slack_index.tolist()])
    casadi_options = options.casadi_options(stages)
    callback = None
    if options.stop_at_deadline:
        callback = deadline.DeadlineCallback(stages.n_z, int(stages.constraints.numel()), nlp.n_p)
        casadi_options["iteration_callback"] = callback
    problem = {"x": stages.z, "p": stages.p, "f": objective, "g": stages.constraints}
    solver = ca.nlpsol("fatrop_" + ("soft" if slacks.size else "hard"), "fatrop", problem, casadi_options)
    return _Program(solver, stages, slacks, callback)


_PROGRAMS: dict[tuple, _Program] = {}
MAX_SHARED_PROGRAMS = 16


def shared_program(world: World, options: FatropOptions, soft: SoftConstraints | None) -> _Program:
    """The compiled program of a structure, options and slacks: built once per process."""
    key = (world, options, None if soft is None else soft.key())
    if key not in _PROGRAMS:
        if len(_PROGRAMS) >= MAX_SHARED_PROGRAMS:
            del _PROGRAMS[next(iter(_PROGRAMS))]
        _PROGRAMS[key] = _compile(world, options, soft)
    return _PROGRAMS[key]


class FatropPlanner(CandidateSolver):
    """Solves the world's NLP with FATROP; ``soft`` turns on per-group L1 slacks."""

    def __init__(self, options: FatropOptions | None = None, soft: SoftConstraints | None = None):
        self.options = options or FatropOptions()
        self.soft = soft
        self.name = "fatrop-soft" if soft is not None else "fatrop"

    def program(self, world: World, candidates: int | None = None) -> _Program:
        """The compiled problem of a structure (built on first use, then shared in the process),
        on ``candidates`` segments per point (default: the options')."""
        candidates = self.options.corridor_candidates if candidates is None else candidates
        return shared_program(world, replace(self.options, corridor_candidates=candidates), self.soft)

    def _solve(self, program: _Program, instance: ProblemInstance, nlp: TrajectoryNLP, p: np.ndarray,
               warm_start: Plan | None) -> Plan:
        stages, slacks = program.stages, program.slacks
        y0 = plan_vector(nlp, warm_start) if warm_start is not None else default_guess(instance.world.nlp(), instance)
        z0 = stages.initial_point(y0, instance.parameters["previous_control"], slacks.initial(nlp, y0, p))
        try:
            with deadline.native_section():
                solution = program.solver(x0=z0, p=p, lbx=stages.lbz, lbg=stages.lbg, ubg=stages.ubg)
        except RuntimeError as error:
            return Plan(*nlp.variables.split(y0), status=SolveStatus.NUMERICAL_ERROR,
                        diagnostics={"error": str(error).splitlines()[-1]})
        stats = program.solver.stats()
        z = np.asarray(solution["x"]).ravel()
        y, slack = z[stages.y_index], z[stages.slack_index]
        rows = np.asarray(solution["g"]).ravel()
        h, g = rows[stages.h_rows], rows[stages.g_rows].copy()
        g[slacks.rows] += slack  # the solver's rows are g - s on softened rows
        penalty = slacks.penalty(slack)
        violations = nlp.violations_of(g, h)
        lam_rows, lam_z = np.asarray(solution["lam_g"]).ravel(), np.asarray(solution["lam_x"]).ravel()
        diagnostics: dict[str, Any] = {
            "return_status": int(stats["return_status"]),
            "unified_return_status": str(stats.get("unified_return_status", "")),
            "solver_time_s": float(stats.get("t_wall_total", np.nan)),
            **slacks.diagnostics(slack),
        }
        states, controls = nlp.variables.split(y)
        return Plan(
            states=states,
            controls=controls,
            status=self._status(int(stats["return_status"]), violations),
            iterations=int(stats.get("iter_count", 0)),
            objective=float(solution["f"]) - penalty,
            violations=violations,
            diagnostics=diagnostics,
            # In IPOPT's layout ([h, g] rows; y then the slacks), so either solver can warm-start the other.
            dual=DualSolution(np.concatenate([lam_rows[stages.h_rows], lam_rows[stages.g_rows]]),
                              np.concatenate([lam_z[stages.y_index], lam_z[stages.slack_index]])),
        )

    def _status(self, return_status: int, violations: Mapping[str, float]) -> SolveStatus:
        if return_status in FATROP_STATUS:
            return FATROP_STATUS[return_status]
        if deadline.expired():
            return SolveStatus.TIME_LIMIT
        worst = max(violations.values(), default=0.0)
        return SolveStatus.INFEASIBLE if worst > 1e3 * self.options.constr_viol_tol else SolveStatus.NUMERICAL_ERROR


@register("fatrop")
def _make_fatrop(options: FatropOptions | None = None) -> FatropPlanner:
    """Hard-constraint MPC with the structure-exploiting solver."""
    return FatropPlanner(options)


@register("fatrop-soft")
def _make_fatrop_soft(options: FatropOptions | None = None, soft: SoftConstraints | None = None) -> FatropPlanner:
    """Same NLP with L1 slacks per inequality group."""
    return FatropPlanner(options, soft or SoftConstraints())
