"""The closed loop: any controller (a planner with its tracker, or an expert) in any environment.

The true kinematics are the world's continuous-time model integrated with RK4 at
``integration_dt``, finer than the planner's Euler step, so there is honest model mismatch. The
simulator replans every ``env.sim_dt``. What happens when a planner fails is an explicit policy
(:class:`FailurePolicy`), recorded on every step it applies to.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from dcil_opt import NUMPY, Dynamics, Plan, Planner, SolveStatus

from .environment import Environment, EpisodeRecord, Outcome, StepRecord
from .trackers import Tracker


class FailurePolicy(str, enum.Enum):
    """What the closed loop does when the planner returns a failed status."""

    BRAKE = "brake"  # brake to a stop
    KEEP_PREVIOUS = "keep_previous"  # keep tracking the last successful plan (brake if none)
    RAISE = "raise"  # end the episode with Outcome.PLANNER_ERROR


class ControlMode(str, enum.Enum):
    TRACK = "track"  # the world's tracker follows the planned states
    FIRST_CONTROL = "first_control"  # apply the plan's first control (MPC style)


class PlannerFailure(RuntimeError):
    """Raised by :class:`PlannerController` under :attr:`FailurePolicy.RAISE`."""


@dataclass(frozen=True)
class Decision:
    """A controller's answer for one step."""

    control: np.ndarray
    plan: Plan | None = None
    fallback: str | None = None


class Controller(Protocol):
    def reset(self, env: Environment) -> None: ...

    def act(self, env: Environment, state: np.ndarray, previous_control: np.ndarray, time_s: float) -> Decision: ...


class PlannerController:
    """A :class:`~dcil_opt.Planner` plus a tracker and a failure policy, replanning every step.

    The previous successful plan, shifted to the current time and re-unrolled from the measured
    state, is the warm start of the next solve.
    """

    def __init__(self, planner: Planner, tracker: Tracker, failure_policy: FailurePolicy = FailurePolicy.BRAKE,
                 control_mode: ControlMode = ControlMode.TRACK):
        self.planner = planner
        self.tracker = tracker
        self.failure_policy = FailurePolicy(failure_policy)
        self.control_mode = ControlMode(control_mode)
        self._last: tuple[Plan, float] | None = None

    def reset(self, env: Environment) -> None:
        self.tracker.reset()
        self._last = None

    def act(self, env, state, previous_control, time_s):
        # The planner declares what it observes; the environment renders exactly that.
        instance = env.instance(state, previous_control, time_s, observe=self.planner.observation_spec)
        nlp = instance.world.nlp()
        warm_start = shifted_plan(self._last[0], time_s - self._last[1], state, nlp) if self._last else None
        plan = self.planner.plan(instance, warm_start)
        if plan.status.is_success or plan.status is SolveStatus.FALLBACK:
            # A FALLBACK plan is the planner's own flagged substitute (the hybrid's DCIL plan):
            # followed, and recorded as such.
            self._last = (plan, time_s)
            fallback = "planner_fallback" if plan.status is SolveStatus.FALLBACK else None
            return Decision(self._follow(plan, 0.0, state, env), plan, fallback)
        if self.failure_policy is FailurePolicy.RAISE:
            raise PlannerFailure(f"{self.planner.name}: {plan.status.value} at t = {time_s:.2f} s")
        if self.failure_policy is FailurePolicy.KEEP_PREVIOUS and self._last is not None:
            previous, made_at = self._last
            if time_s - made_at < nlp.horizon * nlp.dt:
                return Decision(self._follow(previous, time_s - made_at, state, env), plan, "keep_previous")
        return Decision(env.brake_control(state, previous_control), plan, "brake")

    def _follow(self, plan: Plan, elapsed_s: float, state: np.ndarray, env: Environment) -> np.ndarray:
        dt = env.world.dt
        if self.control_mode is ControlMode.FIRST_CONTROL:
            k = int(min(np.floor(elapsed_s / dt + 1e-9), len(plan.controls) - 1))
            return np.asarray(plan.controls[k], float)
        return self.tracker.control(np.asarray(plan.states), dt, elapsed_s, state, env.sim_dt)


def shifted_plan(plan: Plan, elapsed_s: float, state: np.ndarray, nlp) -> Plan:
    """The plan's controls sampled ``elapsed_s`` later (the last one held), unrolled from ``state``."""
    times = elapsed_s + np.arange(nlp.horizon) * nlp.dt
    index = np.minimum((times / nlp.dt + 1e-9).astype(int), nlp.horizon - 1)
    controls = np.asarray(plan.controls)[index]
    # The multipliers are passed on unshifted: a solver that warm-starts duals gets a close guess.
    return Plan(nlp.unroll(np.asarray(state, float), controls, NUMPY), controls, plan.status, dual=plan.dual)


def rk4_step(dynamics: Dynamics, state: np.ndarray, control: np.ndarray, duration: float, substep: float) -> np.ndarray:
    """Integrate the continuous-time model over ``duration`` with RK4 steps of at most ``substep``."""
    n = max(1, int(np.ceil(duration / substep - 1e-9)))
    h = duration / n
    x = np.asarray(state, float)
    for _ in range(n):
        k1 = dynamics.derivative(x, control, NUMPY)
        k2 = dynamics.derivative(x + 0.5 * h * k1, control, NUMPY)
        k3 = dynamics.derivative(x + 0.5 * h * k2, control, NUMPY)
        k4 = dynamics.derivative(x + h * k3, control, NUMPY)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class SimulatorConfig:
    integration_dt: float = 0.025  # s, RK4 sub-step of the true kinematics
    max_steps: int | None = None  # safety cap on top of the environment's own time limit

    def __post_init__(self) -> None:
        if not self.integration_dt > 0:
            raise ValueError(f"SimulatorConfig.integration_dt must be > 0 s, got {self.integration_dt!r}")


def advance(env: Environment, state: np.ndarray, control: np.ndarray, integration_dt: float) -> np.ndarray:
    """The state one simulator step after ``state`` under the actuators' ``control``: what of it
    takes effect (:meth:`Environment.effective_control`) integrated, then settled."""
    effective = env.effective_control(state, control)
    return env.settle(rk4_step(env.world.dynamics, state, effective, env.sim_dt, integration_dt))


def run_episode(env: Environment, controller: Controller, config: SimulatorConfig = SimulatorConfig()) -> EpisodeRecord:
    """Run one closed-loop episode and return its full record (no side effects)."""
    state, previous_control, time_s = env.initial_state(), env.initial_control(), 0.0
    controller.reset(env)
    steps: list[StepRecord] = []
    outcome: Outcome | None = None
    while outcome is None:
        try:
            decision = controller.act(env, state, previous_control, time_s)
        except PlannerFailure as failure:
            return _record(env, Outcome.PLANNER_ERROR, steps, state, {"error": str(failure)})
        control = env.saturate(np.asarray(decision.control, float), previous_control)
        next_state = advance(env, state, control, config.integration_dt)
        events, progress = env.judge(state, next_state, time_s + env.sim_dt)
        plan = decision.plan
        steps.append(StepRecord(
            time_s=time_s, state=state, control=control,
            status=None if plan is None else plan.status,
            solve_time_s=0.0 if plan is None else float(plan.solve_time_s),
            iterations=0 if plan is None else int(plan.iterations),
            plan_states=None if plan is None else np.asarray(plan.states),
            plan_controls=None if plan is None else np.asarray(plan.controls),
            plan_violations={} if plan is None else dict(plan.violations),
            fallback=decision.fallback, events=events, progress_m=progress,
        ))
        state, previous_control, time_s = next_state, control, time_s + env.sim_dt
        outcome = env.outcome(state, time_s, steps)
        if outcome is None and config.max_steps is not None and len(steps) >= config.max_steps:
            outcome = Outcome.TIMEOUT
    return _record(env, outcome, steps, state, {})


def _record(env: Environment, outcome: Outcome, steps: list[StepRecord], state: np.ndarray, extra: dict) -> EpisodeRecord:
    return EpisodeRecord(env.world.name, env.episode_id, outcome, tuple(steps), np.asarray(state, float),
                         env.sim_dt, {**env.info(), **extra})
