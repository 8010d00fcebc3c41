"""Planners timed against each other on the same steps, interleaved: every step is planned by each
planner in turn before the next step, so that a change of load on the machine (another process, a
frequency step) falls on all of them alike instead of on whichever ran its batch at the time. The
order rotates from step to step, so no planner always runs right after another's caches."""

from __future__ import annotations

import time
from typing import Mapping, Sequence

import numpy as np

from dcil_opt import Plan, Planner, ProblemInstance

Step = tuple[ProblemInstance, Plan | None]
"""An instance and the warm start it is planned from (None: cold)."""


def interleaved_plans(planners: Mapping[str, Planner], steps: Sequence[Step]) -> dict[str, tuple[np.ndarray, list[Plan]]]:
    """Each planner's wall times (s) of ``plan()`` and plans on ``steps``, interleaved, after one
    untimed call each on the first step (which builds its solver)."""
    for planner in planners.values():
        planner.plan(*steps[0])
    walls: dict[str, list[float]] = {name: [] for name in planners}
    plans: dict[str, list[Plan]] = {name: [] for name in planners}
    names = list(planners)
    for k, (instance, warm_start) in enumerate(steps):
        for name in names[k % len(names):] + names[:k % len(names)]:
            started = time.perf_counter()
            plans[name].append(planners[name].plan(instance, warm_start))
            walls[name].append(time.perf_counter() - started)
    return {name: (np.array(walls[name]), plans[name]) for name in planners}


def largest_state_difference(plans: Sequence[Plan], references: Sequence[Plan]) -> float:
    """The largest absolute difference between the planned states of two planners, step by step."""
    return max(float(np.abs(np.asarray(p.states) - np.asarray(r.states)).max()) for p, r in zip(plans, references))
