"""The direct solvers against today's IPOPT: FATROP, and both on candidate segments
(:mod:`solvers.candidates`), timed interleaved on the same steps (:mod:`.interleave`), their plans
compared at tolerance 1e-10. ``studies.runtime`` and ``studies.benchmarks.solver`` print these lines.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from dcil_opt import Plan, Planner, ProblemInstance
from sims.simulator import FailurePolicy, PlannerController, SimulatorConfig, run_episode
from solvers import make_planner

from ..worlds import study_world
from .episodes import STUDY_FATROP, STUDY_IPOPT, environment
from .interleave import Step, interleaved_plans, largest_state_difference

# Candidate segments per point of the driving searches in the comparisons: the studies' FATROP's.
CANDIDATES = STUDY_FATROP.corridor_candidates
# The studies' settings of the direct solvers, and where the plans are compared: where both
# interior-point methods are tight (at the studies' 1e-8 they stop up to ~1e-4 apart on driving),
# tolerance 1e-10 with room to reach it.
STUDIED = {"ipopt": STUDY_IPOPT, "fatrop": STUDY_FATROP}
TIGHT = {"ipopt": replace(STUDY_IPOPT, tol=1e-10, constr_viol_tol=1e-10, max_iter=500, max_cpu_time_s=None),
         "fatrop": replace(STUDY_FATROP, tol=1e-10, constr_viol_tol=1e-10, max_iter=500)}
ROBOT_P50 = "fatrop / ipopt p50 (robot first steps)"
DRIVING_P50 = "fatrop / ipopt p50 (driving first steps, fatrop on candidate segments)"
CANDIDATE_P50 = "ipopt on candidate segments / ipopt p50 (driving first steps)"
ROUTE_P95 = "fatrop / ipopt p95 (driving closed-loop route, fatrop on candidate segments)"
ROBOT_PLANS = "largest state difference, fatrop against ipopt at tolerance 1e-10 (robot first steps)"


def driving_plans(name: str) -> str:
    """The line of ``name``'s driving plans against ipopt's at tolerance 1e-10."""
    return f"largest state difference, {name} against ipopt at tolerance 1e-10 (driving first steps)"


# The speed issue's targets: ratios at most these, plans within 1e-6.
DIRECT_TARGETS = {ROBOT_P50: 0.25, DRIVING_P50: 0.25, CANDIDATE_P50: 0.5, ROUTE_P95: 0.3, ROBOT_PLANS: 1e-6,
                  driving_plans("fatrop on candidates"): 1e-6, driving_plans("ipopt on candidates"): 1e-6}


class RecordingPlanner:
    """Passes plan() on and keeps every (instance, warm start, plan) of the closed loop."""

    def __init__(self, planner: Planner):
        self.planner, self.name, self.observation_spec = planner, planner.name, planner.observation_spec
        self.steps: list[tuple[ProblemInstance, Plan | None, Plan]] = []

    def plan(self, instance: ProblemInstance, warm_start: Plan | None = None) -> Plan:
        plan = self.planner.plan(instance, warm_start)
        self.steps.append((instance, warm_start, plan))
        return plan


def closed_loop_route_steps(route_length_m: float, max_steps: int) -> list[tuple[ProblemInstance, Plan | None, Plan]]:
    """Every ipopt step (instance, warm start, plan) while driving test town 0's first route of
    ``route_length_m`` (m) in the closed loop, at most ``max_steps`` steps."""
    planner = RecordingPlanner(make_planner("ipopt", options=STUDY_IPOPT))
    env = environment(study_world("driving").scenario(0, town_seed=0, route_length_m=route_length_m))
    run_episode(env, PlannerController(planner, study_world("driving").sim.tracker(), FailurePolicy.BRAKE),
                SimulatorConfig(max_steps=max_steps))
    return planner.steps


def compare_direct_solvers(first_steps: Mapping[str, Sequence[ProblemInstance]], route: Sequence[Step]) -> tuple[dict, dict]:
    """FATROP and candidate segments against today's IPOPT (the studies' settings), interleaved on
    the ``first_steps`` of each world (robot, driving) and on the driving ``route``'s steps
    (replayed from ipopt's warm starts); then the plans of the first steps at tolerance 1e-10.
    The measured lines of :data:`DIRECT_TARGETS` and their notes."""
    measured, notes = {}, {}
    for world, instances in first_steps.items():
        steps = [(instance, None) for instance in instances]
        names = ("ipopt", "fatrop") if world == "robot" else ("ipopt", "fatrop", "ipopt on candidates", "fatrop on candidates")
        timed = interleaved_plans({name: _direct(name, STUDIED) for name in names}, steps)
        tight = interleaved_plans({name: _direct(name, TIGHT) for name in names}, steps)
        p50 = {name: float(np.median(walls)) for name, (walls, _) in timed.items()}
        reference = tight["ipopt"][1]
        if world == "robot":
            measured[ROBOT_P50] = p50["fatrop"] / p50["ipopt"]
            measured[ROBOT_PLANS] = largest_state_difference(tight["fatrop"][1], reference)
            continue
        measured[DRIVING_P50] = p50["fatrop on candidates"] / p50["ipopt"]
        measured[CANDIDATE_P50] = p50["ipopt on candidates"] / p50["ipopt"]
        for name in ("fatrop on candidates", "ipopt on candidates"):
            measured[driving_plans(name)] = largest_state_difference(tight[name][1], reference)
        # Without a warm start a candidate solve also starts elsewhere (the lane guess, not the held
        # control): the iterations say how much of the time that start saves.
        iterations = {name: float(np.median([p.iterations for p in plans])) for name, (_, plans) in timed.items()}
        notes[DRIVING_P50] = (f"{len(steps)} first steps; fatrop on every segment {p50['fatrop'] / p50['ipopt']:.2f}; "
                              f"candidate solves: {_endings(timed['fatrop on candidates'][1])}, from the lane guess; "
                              f"median iterations {iterations['fatrop on candidates']:g} against {iterations['fatrop']:g}")
        notes[CANDIDATE_P50] = (f"candidate solves: {_endings(timed['ipopt on candidates'][1])}, from the lane guess; "
                                f"median iterations {iterations['ipopt on candidates']:g} against {iterations['ipopt']:g}")
    replayed = interleaved_plans({name: _direct(name, STUDIED) for name in ("ipopt", "fatrop on candidates")}, route)
    p95 = {name: float(np.percentile(walls, 95)) for name, (walls, _) in replayed.items()}
    measured[ROUTE_P95] = p95["fatrop on candidates"] / p95["ipopt"]
    differ = sum(a.status is not b.status for a, b in zip(replayed["ipopt"][1], replayed["fatrop on candidates"][1]))
    notes[ROUTE_P95] = (f"the {len(route)} steps of the ipopt route replayed from ipopt's warm starts: p95 "
                        f"{1e3 * p95['fatrop on candidates']:.1f} against {1e3 * p95['ipopt']:.1f} ms; statuses differ "
                        f"on {differ}; candidate solves: {_endings(replayed['fatrop on candidates'][1])}")
    return measured, notes


def _direct(name: str, options: Mapping[str, object]) -> Planner:
    """The direct planner ``name`` ("ipopt", "fatrop", or either "on candidates") with ``options`` by method."""
    method = name.split()[0]
    candidates = CANDIDATES if name.endswith("on candidates") else 0
    return make_planner(method, options=replace(options[method], corridor_candidates=candidates))


def _endings(plans: Sequence[Plan]) -> str:
    """How the candidate solves of ``plans`` ended, counted."""
    counts = Counter(p.diagnostics.get("candidates", "none") for p in plans)
    return ", ".join(f"{ending} {count}" for ending, count in sorted(counts.items()))
