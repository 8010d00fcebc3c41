"""Solving on candidate segments (solvers.candidates): IPOPT and FATROP reach the plans they reach
on every segment, with and without a warm start; a failed candidate solve or candidates that do
not hold fall back to the NLP itself, and say so."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dcil_opt import Plan, SolveStatus, load_instance
from solvers import FatropOptions, IpoptOptions, make_planner
from solvers.candidates import MAX_CANDIDATE_SOLVES, solve_on_candidates

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
# At 1e-10 the cold driving plans differ by 2e-6 in the speed that rides the speed limit (an
# interior point stops at a different distance from an active bound): compared where both are tighter.
TIGHT = dict(tol=1e-12, constr_viol_tol=1e-12)
OPTIONS = {"ipopt": IpoptOptions(**TIGHT), "fatrop": FatropOptions(**TIGHT)}


@pytest.mark.parametrize("method", sorted(OPTIONS))
def test_candidate_solves_reach_the_plan_on_every_segment(method):
    instance = load_instance(EXAMPLES / "driving.json")
    reference = make_planner(method, options=OPTIONS[method]).plan(instance)
    planner = make_planner(method, options=replace(OPTIONS[method], corridor_candidates=3))
    cold = planner.plan(instance)
    assert cold.status is reference.status is SolveStatus.SOLVED
    assert cold.diagnostics["candidates"] == "held after 1"
    assert np.abs(cold.states - reference.states).max() <= 1e-6
    assert cold.violations == pytest.approx(reference.violations, abs=1e-9)
    warm = planner.plan(instance, reference)
    assert warm.diagnostics["candidates"] == "held after 1"
    assert np.abs(warm.states - reference.states).max() <= 1e-6


def test_the_robot_world_has_no_candidates_to_choose():
    instance = load_instance(EXAMPLES / "robot.json")
    plan = make_planner("ipopt", options=IpoptOptions(corridor_candidates=3)).plan(instance)
    assert plan.status is SolveStatus.SOLVED and "candidates" not in plan.diagnostics
    np.testing.assert_array_equal(plan.states, make_planner("ipopt").plan(instance).states)


class ScriptedSolves:
    """A stand-in solver: each call's plan from a script, and what every call was given."""

    def __init__(self, instance, statuses, moves):
        self.instance, self.statuses, self.moves, self.calls = instance, list(statuses), list(moves), []
        self.reference = make_planner("ipopt").plan(instance)

    def __call__(self, candidates, p, start):
        self.calls.append((candidates, p, start))
        if not candidates:  # the NLP itself
            return Plan(self.reference.states, self.reference.controls, SolveStatus.SOLVED, iterations=7,
                        diagnostics={"solver_time_s": 0.5})
        # A plan that stands still at the start or drives ahead: candidates chosen on the one never
        # hold on the other.
        states = self.reference.states
        if self.moves.pop(0) == "stand":
            states = np.repeat(states[:1], len(states), axis=0)
        return Plan(states, self.reference.controls, self.statuses.pop(0), iterations=5,
                    diagnostics={"solver_time_s": 0.25})


@pytest.mark.parametrize("statuses, moves, ending, status", [
    ([SolveStatus.SOLVED], ["drive"], "held after 1", SolveStatus.SOLVED),
    ([SolveStatus.SOLVED] * 2, ["stand", "stand"], "held after 2", SolveStatus.SOLVED),
    ([SolveStatus.INFEASIBLE], ["drive"], "fallback after 1", SolveStatus.SOLVED),
    ([SolveStatus.SOLVED] * MAX_CANDIDATE_SOLVES, ["stand", "drive"], f"fallback after {MAX_CANDIDATE_SOLVES}",
     SolveStatus.SOLVED),
    ([SolveStatus.TIME_LIMIT], ["drive"], "time limit in 1", SolveStatus.TIME_LIMIT),
], ids=["held", "held after a re-choice", "failed", "never held", "out of time"])
def test_candidates_hold_or_fall_back_to_every_segment_and_say_so(statuses, moves, ending, status):
    instance = load_instance(EXAMPLES / "driving.json")
    warm = make_planner("ipopt").plan(instance)
    for warm_start in (None, warm):
        solves = ScriptedSolves(instance, statuses, moves)
        plan = solve_on_candidates(instance, warm_start, 3, solves)
        assert plan.diagnostics["candidates"] == ending and plan.status is status
        counts = [candidates for candidates, _, _ in solves.calls]
        assert counts == [3] * len(statuses) + ([0] if ending.startswith("fallback") else [])
        assert plan.iterations == 5 * len(statuses) + (7 if ending.startswith("fallback") else 0)
        assert plan.diagnostics["solver_time_s"] == pytest.approx(0.25 * len(statuses) + (0.5 if ending.startswith("fallback") else 0))
        candidate_nlp = instance.world.candidate_nlp(3)
        assert all(len(p) == candidate_nlp.n_p for candidates, p, _ in solves.calls if candidates)
        if ending.startswith("fallback"):
            # The NLP itself, at the instance's own parameters, from the caller's warm start.
            _, p, start = solves.calls[-1]
            np.testing.assert_array_equal(p, instance.parameter_vector)
            assert start is warm_start
        if ending == "held after 2":  # the second solve starts from the first's plan
            assert solves.calls[1][2].status is SolveStatus.SOLVED and np.all(solves.calls[1][2].states == warm.states[:1])
