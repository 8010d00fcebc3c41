"""IPOPT through CasADi ``nlpsol``: the hard-constraint MPC reference and its L1-soft variant.

The solver is built once per world structure (the NLP's parameters p change per call). With
:class:`~solvers.soft.SoftConstraints`, every inequality of a softened group gets an L1-priced
slack (:mod:`solvers.soft`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import casadi as ca
import numpy as np

from dcil_opt import DualSolution, Plan, ProblemInstance, SolveStatus, TrajectoryNLP, World
from dcil_opt.stages import slack_selection

from . import deadline
from .base import default_guess, plan_vector, register
from .candidates import CandidateSolver
from .soft import SlackLayout, SoftConstraints

# IPOPT's return_status (as CasADi reports it) onto the common vocabulary.
IPOPT_STATUS: dict[str, SolveStatus] = {
    "Solve_Succeeded": SolveStatus.SOLVED,
    "Solved_To_Acceptable_Level": SolveStatus.SOLVED_INACCURATE,
    "Feasible_Point_Found": SolveStatus.SOLVED_INACCURATE,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITER,
    "Maximum_CpuTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": SolveStatus.TIME_LIMIT,
    "User_Requested_Stop": SolveStatus.TIME_LIMIT,  # only the deadline callback stops IPOPT
}
# Statuses that end in a point IPOPT could not make feasible: infeasible when the point really is.
RESTORATION_STATUSES = {"Restoration_Failed", "Search_Direction_Becomes_Too_Small", "Error_In_Step_Computation"}


@dataclass(frozen=True)
class IpoptOptions:
    """IPOPT settings (names as IPOPT's where they map one to one)."""

    max_iter: int = 500
    tol: float = 1e-8
    constr_viol_tol: float = 1e-8
    acceptable_tol: float = 1e-6
    # IPOPT's default (1e-2) would let an "acceptable" hard solution violate a lane by 1 cm.
    acceptable_constr_viol_tol: float = 1e-6
    max_wall_time_s: float = 30.0
    # IPOPT's max_cpu_time (None: IPOPT's own, no limit). A budget in CPU seconds does not depend on
    # what else runs on the machine, so a solve it stops is stopped under any load.
    max_cpu_time_s: float | None = None
    linear_solver: str = "mumps"
    # Adaptive barrier updates: on the driving NLP's kinks (closest-segment switches) the
    # monotone default was seen to cycle to max_iter where adaptive converged in ~20 iterations.
    mu_strategy: str = "adaptive"
    # Warm start (docs/design.md §5): compiled into the solver, so it applies to every solve; give these
    # options to a planner that is handed warm starts with multipliers.
    warm_start_init_point: bool = False
    mu_init: float | None = None
    warm_start_bound_push: float | None = None
    warm_start_mult_bound_push: float | None = None
    extra: tuple[tuple[str, Any], ...] = ()  # any other IPOPT option, as (name, value) pairs
    # Stop at the deadline of solvers.deadline.wall_clock_limit (an iteration callback: about 80 us
    # per iteration, so only the CLI, which bounds its whole call, turns it on).
    stop_at_deadline: bool = False
    # Segments per point that the closest-segment searches look at (solvers.candidates); 0: all.
    corridor_candidates: int = 0

    def casadi_options(self) -> dict[str, Any]:
        ipopt: dict[str, Any] = {
            "max_iter": self.max_iter,
            "tol": self.tol,
            "constr_viol_tol": self.constr_viol_tol,
            "acceptable_tol": self.acceptable_tol,
            "acceptable_constr_viol_tol": self.acceptable_constr_viol_tol,
            "max_wall_time": self.max_wall_time_s,
            "linear_solver": self.linear_solver,
            "mu_strategy": self.mu_strategy,
            "print_level": 0,
            "sb": "yes",
        }
        if self.warm_start_init_point:
            ipopt["warm_start_init_point"] = "yes"
        for name in ("mu_init", "warm_start_bound_push", "warm_start_mult_bound_push"):
            if getattr(self, name) is not None:
                ipopt[name] = getattr(self, name)
        if self.max_cpu_time_s is not None:
            ipopt["max_cpu_time"] = self.max_cpu_time_s
        ipopt.update(dict(self.extra))
        return {
            "ipopt": ipopt,
            "print_time": False,
            "record_time": True,
            "error_on_fail": False,
            "expand": True,
            # The parameters' multipliers are never read; computing them costs one more reverse
            # pass over the whole NLP after every solve (about 3 % of a driving step).
            "calc_lam_p": False,
        }


@dataclass(frozen=True)
class _Program:
    """One compiled IPOPT problem and what is needed to call it and read it back."""

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    slacks: SlackLayout  # after y in x
    callback: Any = None  # the deadline callback the solver calls (kept alive with it)


def _compile(nlp: TrajectoryNLP, options: IpoptOptions, soft: SoftConstraints | None) -> _Program:
    y, p, objective, h, g = nlp.symbolic(ca.SX)
    slacks = SlackLayout.of(nlp, soft)
    slack = ca.SX.sym("s", slacks.size)
    if slacks.size:
        g = g - ca.mtimes(slack_selection(nlp.n_g, slacks.rows), slack)
        objective = objective + ca.dot(ca.DM(slacks.weights), slack)
    problem = {"x": ca.vertcat(y, slack), "p": p, "f": objective, "g": ca.vertcat(h, g)}
    n_x = nlp.n_y + slacks.size
    casadi_options = options.casadi_options()
    callback = None
    if options.stop_at_deadline:
        callback = deadline.DeadlineCallback(n_x, nlp.n_h + nlp.n_g, nlp.n_p)
        casadi_options["iteration_callback"] = callback
    solver = ca.nlpsol("ipopt_" + ("soft" if slacks.size else "hard"), "ipopt", problem, casadi_options)
    return _Program(
        solver=solver,
        lbx=np.concatenate([np.full(nlp.n_y, -np.inf), np.zeros(slacks.size)]),
        ubx=np.full(n_x, np.inf),
        lbg=np.concatenate([np.zeros(nlp.n_h), np.full(nlp.n_g, -np.inf)]),
        ubg=np.zeros(nlp.n_h + nlp.n_g),
        slacks=slacks,
        callback=callback,
    )


# Compiled programs shared by every planner of the same options in this process (a CLI call
# or a study worker makes new planners; a driving structure's nlpsol takes seconds to build).
_PROGRAMS: dict[tuple, _Program] = {}
MAX_SHARED_PROGRAMS = 16


def shared_program(world: World, options: IpoptOptions, soft: SoftConstraints | None) -> _Program:
    """The compiled program of a structure, options and slacks: built once per process."""
    key = (world, options, None if soft is None else soft.key())
    if key not in _PROGRAMS:
        if len(_PROGRAMS) >= MAX_SHARED_PROGRAMS:
            del _PROGRAMS[next(iter(_PROGRAMS))]  # the oldest
        _PROGRAMS[key] = _compile(world.candidate_nlp(options.corridor_candidates), options, soft)
    return _PROGRAMS[key]


class IpoptPlanner(CandidateSolver):
    """Solves the world's NLP with IPOPT; ``soft`` turns on per-group L1 slacks."""

    def __init__(self, options: IpoptOptions | None = None, soft: SoftConstraints | None = None):
        self.options = options or IpoptOptions()
        self.soft = soft
        self.name = "ipopt-soft" if soft is not None else "ipopt"
        self._programs: dict[tuple[World, int], _Program] = {}

    def program(self, world: World, candidates: int | None = None) -> _Program:
        """The compiled problem of a structure (built on first use, then reused), on
        ``candidates`` segments per point (default: the options')."""
        candidates = self.options.corridor_candidates if candidates is None else candidates
        if (world, candidates) not in self._programs:
            options = replace(self.options, corridor_candidates=candidates)
            self._programs[world, candidates] = shared_program(world, options, self.soft)
        return self._programs[world, candidates]

    def _solve(self, program: _Program, instance: ProblemInstance, nlp: TrajectoryNLP, p: np.ndarray,
               warm_start: Plan | None) -> Plan:
        y0 = plan_vector(nlp, warm_start) if warm_start is not None else default_guess(instance.world.nlp(), instance)
        slack0 = program.slacks.initial(nlp, y0, p)
        arguments = dict(
            x0=np.concatenate([y0, slack0]), p=p,
            lbx=program.lbx, ubx=program.ubx, lbg=program.lbg, ubg=program.ubg,
        )
        dual = warm_start.dual if warm_start is not None else None
        if dual is not None and dual.constraints.shape == program.lbg.shape and dual.variables.shape == program.lbx.shape:
            arguments.update(lam_g0=dual.constraints, lam_x0=dual.variables)
        try:
            with deadline.native_section():
                solution = program.solver(**arguments)
        except RuntimeError as error:  # CasADi raises on e.g. NaN in a user callback
            return Plan(*nlp.variables.split(y0), status=SolveStatus.NUMERICAL_ERROR,
                        diagnostics={"error": str(error).splitlines()[-1]})
        stats = program.solver.stats()
        x = np.asarray(solution["x"]).ravel()
        y, slack = x[: nlp.n_y], x[nlp.n_y :]
        # The solver's own constraint values: h, then g - s (add the slacks back to get g).
        constraints = np.asarray(solution["g"]).ravel()
        h, g = constraints[: nlp.n_h], constraints[nlp.n_h :].copy()
        g[program.slacks.rows] += slack
        penalty = program.slacks.penalty(slack)
        violations = nlp.violations_of(g, h)
        iterations = stats.get("iterations", {})
        diagnostics: dict[str, Any] = {
            "return_status": stats["return_status"],
            "solver_time_s": float(stats.get("t_wall_total", np.nan)),
            "primal_infeasibility": float(iterations["inf_pr"][-1]) if iterations.get("inf_pr") else np.nan,
            "dual_infeasibility": float(iterations["inf_du"][-1]) if iterations.get("inf_du") else np.nan,
        }
        diagnostics.update(program.slacks.diagnostics(slack))
        states, controls = nlp.variables.split(y)
        return Plan(
            states=states,
            controls=controls,
            status=self._status(stats["return_status"], violations),
            iterations=int(stats.get("iter_count", 0)),
            objective=float(solution["f"]) - penalty,
            violations=violations,
            diagnostics=diagnostics,
            dual=DualSolution(np.asarray(solution["lam_g"]).ravel(), np.asarray(solution["lam_x"]).ravel()),
        )

    def _status(self, return_status: str, violations: Mapping[str, float]) -> SolveStatus:
        if return_status in IPOPT_STATUS:
            return IPOPT_STATUS[return_status]
        if return_status in RESTORATION_STATUSES:
            # IPOPT gave up while still infeasible: report that; else it is a numerical failure.
            worst = max(violations.values(), default=0.0)
            return SolveStatus.INFEASIBLE if worst > 1e3 * self.options.constr_viol_tol else SolveStatus.NUMERICAL_ERROR
        return SolveStatus.NUMERICAL_ERROR


@register("ipopt")
def _make_ipopt(options: IpoptOptions | None = None) -> IpoptPlanner:
    """Hard-constraint MPC reference."""
    return IpoptPlanner(options)


@register("ipopt-soft")
def _make_ipopt_soft(options: IpoptOptions | None = None, soft: SoftConstraints | None = None) -> IpoptPlanner:
    """Same NLP with L1 slacks per inequality group."""
    return IpoptPlanner(options, soft or SoftConstraints())
