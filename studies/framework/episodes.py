"""Closed-loop episodes of the studies: a scenario's environment, each method's controller, per-episode rows.

A :class:`EpisodeTask` is self-contained and picklable (a scenario, a method and the cache paths
of the models it needs), so any executor can run it; :func:`run_episode_task` returns an
:class:`EpisodeResult`: the JSON-ready row of its :class:`~studies.framework.records.EpisodeRow` and a small
trace for the figures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dcil_opt import SolveStatus
from dcil_opt.methods import METHODS, PLANNER_METHODS, SolverOptions, method_spec
from sims.datasets import LearnerFactory
from sims.environment import EpisodeRecord, Outcome
from sims.metrics import recovery
from sims.on_policy import OnPolicyEpisodes
from sims.render import write_animation
from sims.simulator import FailurePolicy, PlannerController, SimulatorConfig, run_episode
from sims.worlds import sim_world
from solvers import FatropOptions, IpoptOptions, QpOptions, make_planner

from ..worlds import study_world
from .budgets import budgeted_planner_options, check_budget
from .models import load_policy, stored_checkpoint
from .records import EpisodeRow, EpisodeTiming
from .scenario import Scenario

# Which trained model each method plans with (dkm-corr and qp reuse DKM's; the hybrids DCIL's).
MODEL_OF = {name: spec.trained_model for name, spec in METHODS.items() if spec.trained_model}
ALL_METHODS = PLANNER_METHODS
# A budget for IPOPT in the closed loop: a warm-started feasible step needs ~10-40 iterations (50
# at most seen, soft, from the wrong lane), while proving a wrong-lane start infeasible took up to
# 500 (1.1 s per step). A solve stopped by the cap is reported as max_iter (or time_limit), a
# failure like any other. The time budget is CPU time: a wall-clock one (2 s until commit a6f8ceb)
# stopped a few hybrid solves in one run and not in another when five processes shared 2 cores,
# so the same seed gave different rows under a different load.
STUDY_IPOPT = IpoptOptions(max_iter=60, max_cpu_time_s=2.0)
# OSQP's default cap (20 000 iterations) made an infeasible driving QP cost 0.7 s per step. In the
# studies it stops at 2000 iterations and 1e-4 tolerances (1e-4 m on a constraint), which about
# halves the iterations of a solve; a capped solve is a failed status (the layer then falls back).
# DAQP (an active-set method, on the QP condensed onto the controls) solves the same QPs as OSQP in
# a fraction of its time (studies.benchmarks.solver); the same cap bounds its iterations.
STUDY_QP = QpOptions(max_iter=2000, eps_abs=1e-4, eps_rel=1e-4, backend="daqp")
# FATROP has no time limit of its own: the same iteration cap as IPOPT's bounds each solve. It searches
# the driving lane boundaries on 3 candidate segments per point (solvers.candidates: the NLP's optimum,
# falling back to every segment where they do not hold, so a step may take up to three capped solves);
# IPOPT stays the reference on every segment.
STUDY_FATROP = FatropOptions(max_iter=STUDY_IPOPT.max_iter, corridor_candidates=3)
STUDY_OPTIONS = {SolverOptions.IPOPT: STUDY_IPOPT, SolverOptions.FATROP: STUDY_FATROP, SolverOptions.QP: STUDY_QP}


@dataclass(frozen=True)
class EpisodeTask:
    scenario: Scenario
    method: str  # a backend name, or "expert"
    models: Mapping[str, str] = field(default_factory=dict)  # trained method -> checkpoint path
    seed: int = 0  # the training seed of the models
    variant: str = ""  # e.g. the loss ablation's norm; reported as "METHOD/VARIANT"
    animation: str | None = None  # also write the episode as a top-down animation (.gif / .mp4) here
    budget: int | None = None  # the level of the method's budget knob (studies.framework.budgets); None: the study's

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"EpisodeTask.method: unknown method {self.method!r}; expected one of "
                             f"{tuple(METHODS)}")
        if self.budget is not None:
            check_budget(self.method, self.budget, "EpisodeTask.budget")

    @property
    def label(self) -> str:
        return f"{self.method}/{self.variant}" if self.variant else self.method


@dataclass(frozen=True)
class EpisodeTrace:
    """What the figures need of an episode: the executed poses, the violation and two plans."""

    time_s: np.ndarray
    states: np.ndarray  # (n + 1, n_x) executed, including the final state
    violation_m: np.ndarray  # per step (see Environment.constraint_violation)
    first_plan: np.ndarray | None  # planned states at t = 0
    recovery_plan: np.ndarray | None  # planned states when it recovered (or at the end)
    recovery_index: int | None
    solve_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the planner's wall time of each step [ms]


@dataclass(frozen=True)
class EpisodeResult:
    row: dict[str, Any]
    trace: EpisodeTrace


def environment(scenario: Scenario):
    """The closed-loop environment of a scenario (the robot's added obstacle included). What a
    learned planner observes comes from its checkpoint, not from the environment's config."""
    return study_world(scenario.world).environment(scenario)


def scenario_label(scenario: Scenario) -> str:
    """The episode id of ``scenario`` in results (world, episode or route, spawn offsets)."""
    return study_world(scenario.world).scenario_label(scenario)


def controller(task: EpisodeTask):
    """The method's controller: an expert, or its planner with the world's tracker (brake on failure)."""
    suite = sim_world(task.scenario.world)
    if task.method == "expert":
        return suite.expert()
    trained = MODEL_OF.get(task.method)
    if trained is not None and trained not in task.models:
        raise ValueError(f"method {task.method!r} needs a trained {trained!r} model")
    return planner_controller(task.scenario.world, task.method, trained and task.models[trained], task.budget)


def planner_controller(world: str, method: str, checkpoint: str | None = None, budget: int | None = None):
    """``method``'s planner (on the model at path ``checkpoint``, if it plans with one; its knob at
    ``budget``, if given) with the world's tracker, braking when a step fails: the studies'
    closed-loop controller."""
    planner = study_planner(method, None if checkpoint is None else load_policy(checkpoint), budget)
    return PlannerController(planner, sim_world(world).tracker(), FailurePolicy.BRAKE)


def learner_factory(cache: str | Path, world: str, zoo: str | Path | None) -> LearnerFactory:
    """What builds the learner of a data set's on-policy episodes: the trained model that
    :class:`~sims.on_policy.OnPolicyEpisodes` names, from the cache, else from the zoo at ``zoo``
    (None: not looked in; :func:`~studies.framework.models.stored_checkpoint`), in the closed loop
    of the studies (picklable, for the executors' workers)."""
    return partial(_learner, str(cache), world, None if zoo is None else str(zoo))


def _learner(cache: str, world: str, zoo: str | None, episodes: OnPolicyEpisodes):
    found = stored_checkpoint(episodes.model_key, episodes.method, world, cache, zoo)
    if found is None:
        raise ValueError(f"DatasetSpec.on_policy: no {episodes.method!r} model {episodes.model_key} in the cache "
                         f"{cache}" + ("" if zoo is None else f" or the zoo {zoo}"))
    return planner_controller(world, episodes.method, str(found.path))


def study_planner(method: str, policy=None, budget: int | None = None):
    """The planner of ``method`` with the studies' solver options, on ``policy`` (a loaded model)
    for the methods that plan with one, with its budget knob at ``budget`` if given."""
    options: dict[str, Any] = {}
    if method_spec(method).options in STUDY_OPTIONS:
        options["options"] = STUDY_OPTIONS[method_spec(method).options]
    if budget is not None:
        options = budgeted_planner_options(method, budget, options)
    if policy is not None:
        options["policy"] = policy
    return make_planner(method, **options)


def run_episode_task(task: EpisodeTask) -> EpisodeResult:
    """Run one closed-loop episode and measure it. A planner that raises is a failed episode
    (outcome ``planner_error`` with the message), never a crashed study."""
    env = environment(task.scenario)
    max_steps = None if task.scenario.time_limit_s is None else int(round(task.scenario.time_limit_s / env.sim_dt))
    started = time.perf_counter()
    try:
        record = run_episode(env, controller(task), SimulatorConfig(max_steps=max_steps))
    except Exception as error:  # noqa: BLE001 - a backend's bug must end this episode, not the study
        return _error_result(task, env, f"{type(error).__name__}: {error}")
    wall_s = time.perf_counter() - started
    if task.animation is not None:
        write_animation(env, record, task.animation, view_m=sim_world(task.scenario.world).animation_view_m)
    return measure(task, env, record, wall_s)


def task_name(task: EpisodeTask) -> str:
    """A file name for a task: method (and variant), its budget level, seed and scenario."""
    budget = "" if task.budget is None else f"-budget{task.budget}"
    return f"{task.label.replace('/', '-')}{budget}-seed{task.seed}-{scenario_label(task.scenario)}"


def measure(task: EpisodeTask, env, record: EpisodeRecord, wall_s: float) -> EpisodeResult:
    """The per-episode row and trace of a finished episode."""
    steps = record.steps
    violations = np.array([env.constraint_violation(s.state, steps[i - 1].progress_m if i else 0.0)
                           for i, s in enumerate(steps)] or [0.0])
    rec = recovery(violations, record.sim_dt, reached_goal=record.outcome is Outcome.GOAL)
    planned = [s for s in steps if s.status is not None]
    statuses = [s.status for s in planned]
    solve_ms = np.array([1e3 * s.solve_time_s for s in planned])
    timing = EpisodeTiming(wall_s, float(np.median(solve_ms)) if solve_ms.size else None,
                           float(np.percentile(solve_ms, 95)) if solve_ms.size else None)
    row = _row(task, record.outcome.value, len(steps), record.duration_s,
               first_status=statuses[0].value if statuses else "expert",
               first_step_infeasible=bool(statuses and statuses[0] is SolveStatus.INFEASIBLE),
               first_step_failed=bool(statuses and not statuses[0].is_success),
               failed_steps=sum(s.fallback is not None for s in steps),
               infeasible_steps=sum(s is SolveStatus.INFEASIBLE for s in statuses), planner_error=False,
               start_violation_m=rec.start_violation_m, max_violation_m=rec.max_violation_m,
               integrated_violation_m_s=rec.integrated_violation_m_s, recovered=rec.recovered,
               time_to_recover_s=rec.time_to_recover_s, timing=timing,
               max_iterations=max((s.iterations for s in planned), default=None),
               metrics=sim_world(task.scenario.world).episode_metrics(env, record))
    index = None if rec.time_to_recover_s is None else min(int(round(rec.time_to_recover_s / record.sim_dt)),
                                                           len(steps) - 1)
    plans = [s.plan_states for s in steps]
    trace = EpisodeTrace(
        time_s=np.arange(len(violations)) * record.sim_dt,
        states=np.vstack([np.array([s.state for s in steps]).reshape(-1, len(record.final_state)),
                          record.final_state[None]]),
        violation_m=violations,
        first_plan=plans[0] if plans else None,
        recovery_plan=(plans[index] if index is not None else plans[-1]) if plans else None,
        recovery_index=index,
        solve_ms=solve_ms,
    )
    return EpisodeResult(row.as_row(), trace)


def _error_result(task: EpisodeTask, env, message: str) -> EpisodeResult:
    """The row of an episode whose planner raised before it began: the same fields, its message."""
    state = env.initial_state()
    violation = env.constraint_violation(state, 0.0)
    row = _row(task, Outcome.PLANNER_ERROR.value, 0, 0.0, first_status="error", first_step_infeasible=False,
               first_step_failed=True, failed_steps=0, infeasible_steps=0, planner_error=True,
               start_violation_m=violation, max_violation_m=violation, integrated_violation_m_s=0.0,
               recovered=False, time_to_recover_s=None, timing=EpisodeTiming(0.0, None, None), max_iterations=None,
               metrics=sim_world(task.scenario.world).failed_episode_metrics(), error=message)
    trace = EpisodeTrace(np.zeros(1), state[None], np.array([violation]), None, None, None)
    return EpisodeResult(row.as_row(), trace)


def _row(task: EpisodeTask, outcome: str, steps: int, duration_s: float, **fields: Any) -> EpisodeRow:
    return EpisodeRow(scenario_label(task.scenario), task.seed, task.label, task.method, task.scenario.world,
                      task.scenario, outcome, steps, duration_s, budget=task.budget, **fields)
