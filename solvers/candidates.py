"""Solving on candidate segments: the NLP's closest-segment searches restricted to a few segments
per point, chosen outside the NLP and checked after the solve.

The driving NLP searches, for every footprint circle and every state of the horizon, the closest
of each lane boundary's segments. That search is most of what CasADi evaluates in g, its Jacobian
and the Lagrangian's Hessian. :meth:`~dcil_opt.worlds.base.World.candidate_nlp` is the same NLP
with each point's search restricted to ``candidates`` consecutive segments given in p; where every
point's closest segment of the whole boundary is among its candidates, its values and derivatives
are the NLP's (tested). :func:`solve_on_candidates` chooses the candidates around the closest
segments of the warm start (without one, of the world's :meth:`~dcil_opt.worlds.base.World.candidate_guess`),
solves, and checks at the solution; where the check fails it chooses again there and solves from
that solution. A failed candidate solve, or a second check that fails, falls back to the NLP
itself from the warm start, so a plan is always the NLP's optimum and every fallback is reported.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from dcil_opt import Plan, ProblemInstance, SolveStatus, TrajectoryNLP, World

from .base import PlannerBase, default_guess

# Candidate solves before the fallback: the first on the warm start's candidates, the second from
# its solution on candidates chosen there. Each solve has the solver's own iteration cap, so a step
# that falls back may take up to three solves' iterations (summed in ``iterations``).
MAX_CANDIDATE_SOLVES = 2

Solve = Callable[[int, np.ndarray, Plan | None], Plan]
"""``(candidates, p, warm start) -> plan``: one solve of ``world.candidate_nlp(candidates)`` at p."""


def solve_on_candidates(instance: ProblemInstance, warm_start: Plan | None, candidates: int, solve: Solve) -> Plan:
    """``solve`` on the instance's candidate NLP until the candidates hold at the solution, else
    on the NLP itself (``candidates`` 0, or a world without segment searches: that at once).

    ``diagnostics["candidates"]`` says how it ended: ``held after N`` candidate solves, or
    ``fallback after N`` when a candidate solve failed or the last one's candidates did not hold
    and the NLP itself was solved from the warm start (its plan and status are then the NLP's).
    A candidate solve stopped by its time limit is returned as it is: the time is spent.
    ``iterations`` and ``diagnostics["solver_time_s"]`` sum every solve of the call.
    """
    world = instance.world
    if world.candidate_nlp(candidates) is world.nlp():
        return solve(0, instance.parameter_vector, warm_start)
    nlp = world.candidate_nlp(candidates)
    start = warm_start if warm_start is not None else world.candidate_guess(instance)
    states = start.states if start is not None else nlp.variables.split(default_guess(world.nlp(), instance))[0]
    iterations, solver_time = 0, 0.0

    def ended(plan: Plan, how: str) -> Plan:
        diagnostics = {**plan.diagnostics, "candidates": how,
                       "solver_time_s": solver_time + plan.diagnostics.get("solver_time_s", 0.0)}
        return replace(plan, iterations=iterations + plan.iterations, diagnostics=diagnostics)

    for solves in range(1, MAX_CANDIDATE_SOLVES + 1):
        chosen = world.segment_candidates(instance.parameters, states, candidates)
        plan = solve(candidates, nlp.parameters.pack({**instance.parameters, **chosen.blocks}), start)
        if plan.status is SolveStatus.TIME_LIMIT:
            return ended(plan, f"time limit in {solves}")
        if plan.status.is_success and chosen.hold(world.closest_segment_indices(instance.parameters, plan.states)):
            return ended(plan, f"held after {solves}")
        iterations, solver_time = iterations + plan.iterations, solver_time + plan.diagnostics.get("solver_time_s", 0.0)
        if not plan.status.is_success:
            break
        start, states = plan, plan.states
    return ended(solve(0, instance.parameter_vector, warm_start), f"fallback after {solves}")


class CandidateSolver(PlannerBase):
    """An NLP solver that plans through :func:`solve_on_candidates` with its options'
    ``corridor_candidates``: it provides the compiled program of a structure and one solve."""

    options: Any  # with a ``corridor_candidates`` field

    @abstractmethod
    def program(self, world: World, candidates: int | None = None) -> Any:
        """The compiled problem of ``world`` on ``candidates`` segments per point (default: the options')."""

    @abstractmethod
    def _solve(self, program: Any, instance: ProblemInstance, nlp: TrajectoryNLP, p: np.ndarray,
               warm_start: Plan | None) -> Plan:
        """One solve of ``nlp`` (the program's) at parameter vector ``p``."""

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        world, candidates = instance.world, self.options.corridor_candidates

        def solve(count: int, p: np.ndarray, start: Plan | None) -> Plan:
            return self._solve(self.program(world, count), instance, world.candidate_nlp(count), p, start)

        if candidates:
            self.program(world, 0)  # the fallback's, built on a structure's first (untimed) call
        return solve_on_candidates(instance, warm_start, candidates, solve)
