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
    """A stand-in solver: the plan of every call, the candidate counts it was called with."""

    def __init__(self, instance, statuses, stay: bool):
        self.instance, self.statuses, self.stay, self.calls = instance, list(statuses), stay, []
        self.reference = make_planner("ipopt").plan(instance)

    def __call__(self, candidates, p, start):
        self.calls.append(candidates)
        status = self.statuses.pop(0) if candidates else SolveStatus.SOLVED
        # Moving away: standing still after the drive ahead was asked for and the drive after standing
        # still, so the candidates chosen on the last plan never hold on the next.
        stand = self.stay and candidates and len(self.calls) % 2 == 1
        states = np.repeat(self.reference.states[:1], len(self.reference.states), axis=0) if stand \
            else self.reference.states
        return Plan(states, self.reference.controls, status, iterations=5)


@pytest.mark.parametrize("statuses, stay, calls", [
    ([SolveStatus.INFEASIBLE], False, [3, 0]),  # a failed candidate solve: at once on every segment
    ([SolveStatus.SOLVED] * MAX_CANDIDATE_SOLVES, True, [3] * MAX_CANDIDATE_SOLVES + [0]),  # never held
    ([SolveStatus.SOLVED], False, [3]),  # held at once
], ids=["failed", "not held", "held"])
def test_candidates_fall_back_to_every_segment_and_say_so(statuses, stay, calls):
    instance = load_instance(EXAMPLES / "driving.json")
    solves = ScriptedSolves(instance, statuses, stay)
    plan = solve_on_candidates(instance, None, 3, solves)
    assert solves.calls == calls and plan.iterations == 5 * len(calls)
    candidate_solves = len([c for c in calls if c])
    ending = "fallback" if calls[-1] == 0 else "held"
    assert plan.diagnostics["candidates"] == f"{ending} after {candidate_solves}"
