"""Interleaved timing: each step is planned by every planner in turn, after one untimed call each."""

from __future__ import annotations

import numpy as np

from dcil_opt import Plan, SolveStatus
from studies.framework.interleave import interleaved_plans, largest_state_difference


class Stub:
    def __init__(self, name, calls, offset):
        self.name, self.calls, self.offset = name, calls, offset

    def plan(self, instance, warm_start=None):
        self.calls.append((self.name, instance))
        return Plan(np.full((3, 2), instance + self.offset), np.zeros((2, 1)), SolveStatus.SOLVED)


def test_steps_are_planned_by_each_planner_in_turn_in_a_rotating_order():
    calls = []
    planners = {"a": Stub("a", calls, 0.0), "b": Stub("b", calls, 0.25)}
    result = interleaved_plans(planners, [(1, None), (2, None), (3, None)])
    assert calls == [("a", 1), ("b", 1), ("a", 1), ("b", 1), ("b", 2), ("a", 2), ("a", 3), ("b", 3)]
    for name in planners:
        walls, plans = result[name]
        assert walls.shape == (3,) and np.all(walls >= 0) and len(plans) == 3
    assert largest_state_difference(result["b"][1], result["a"][1]) == 0.25
