"""The closed-loop environment interface and the episode record the simulator fills.

An :class:`Environment` is one episode of one world: it knows the true kinematics (the world's
continuous-time model, integrated by the simulator with RK4), builds the planner's
:class:`~dcil_opt.ProblemInstance` for a state, saturates applied controls, and judges each step
(events such as collisions or red-light runs, and the end of the episode).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from dcil_opt import ProblemInstance, SolveStatus, World
from dcil_opt.observation import ObservationSpec

from .raster import RasterSpec


class Outcome(str, enum.Enum):
    """Why an episode ended."""

    GOAL = "goal"  # goal region reached / route completed
    COLLISION = "collision"
    TIMEOUT = "timeout"
    BLOCKED = "blocked"  # no progress for the configured time
    ROUTE_DEVIATION = "route_deviation"
    PLANNER_ERROR = "planner_error"  # failure policy "raise"


@dataclass(frozen=True)
class StepRecord:
    """One simulator step: the state at its start, the control applied, what the planner said."""

    time_s: float
    state: np.ndarray
    control: np.ndarray
    status: SolveStatus | None = None  # None for controllers without a planner (experts)
    solve_time_s: float = 0.0
    iterations: int = 0
    plan_states: np.ndarray | None = None
    plan_controls: np.ndarray | None = None
    plan_violations: Mapping[str, float] = field(default_factory=dict)
    fallback: str | None = None  # the failure policy applied this step, if any
    events: tuple[str, ...] = ()  # e.g. "collision", "red_light", "outside_lane"
    progress_m: float = 0.0  # distance along the task (robot: towards the goal; car: along the route)


@dataclass(frozen=True)
class EpisodeRecord:
    """Everything an episode produced; metrics are pure functions of it."""

    world: str
    episode_id: str
    outcome: Outcome
    steps: tuple[StepRecord, ...]
    final_state: np.ndarray
    sim_dt: float
    info: Mapping[str, Any] = field(default_factory=dict)  # e.g. route length, planner dt

    @property
    def duration_s(self) -> float:
        return len(self.steps) * self.sim_dt


class Environment(ABC):
    """One episode of a world, as the simulator sees it."""

    world: World
    sim_dt: float  # s, the simulator (and replanning) step
    episode_id: str

    @abstractmethod
    def initial_state(self) -> np.ndarray: ...

    @abstractmethod
    def initial_control(self) -> np.ndarray: ...

    @abstractmethod
    def instance(self, state: np.ndarray, previous_control: np.ndarray, time_s: float,
                 observe: ObservationSpec | None = None) -> ProblemInstance:
        """The planning step at ``state``. With ``observe`` (what a learned planner declares) the
        observation's image is rendered at that spec; without it the instance carries the
        measurement only."""

    @abstractmethod
    def default_observation(self) -> ObservationSpec:
        """The spec of this environment's configured raster (gymnasium observations, data sets)."""

    @abstractmethod
    def saturate(self, control: np.ndarray, previous_control: np.ndarray) -> np.ndarray:
        """The control the actuators can really apply after ``previous_control`` (bounds, rates)."""

    @abstractmethod
    def judge(self, previous_state: np.ndarray, state: np.ndarray, time_s: float) -> tuple[tuple[str, ...], float]:
        """Events of the step that ended in ``state`` and the progress (m) made so far."""

    @abstractmethod
    def outcome(self, state: np.ndarray, time_s: float, history: list[StepRecord]) -> Outcome | None:
        """The reason the episode ends after this step, or None to go on."""

    def settle(self, state: np.ndarray) -> np.ndarray:
        """The state after integration, with what the model cannot express (e.g. a car's brakes
        do not reverse it) put right. Default: unchanged."""
        return state

    def effective_control(self, state: np.ndarray, control: np.ndarray) -> np.ndarray:
        """What takes effect of the actuators' ``control`` over one step from ``state`` (e.g. a
        car's brakes stop it, they do not reverse it): what the simulator integrates and what a
        data set labels, so that the NLP's dynamics, which know no such limit, reproduce the
        labelled motion. Default: ``control``."""
        return control

    def constraint_violation(self, state: np.ndarray, progress_m: float) -> float:
        """How far (m) the vehicle at ``state`` is outside the NLP's feasible set of positions
        (``progress_m`` as :meth:`judge` returned it, to locate the vehicle). Default: 0."""
        return 0.0

    def brake_control(self, state: np.ndarray, previous_control: np.ndarray) -> np.ndarray:
        """The failure policy "brake": the control that brings the vehicle to a stop."""
        return np.zeros_like(previous_control)

    def info(self) -> dict[str, Any]:
        return {}

    def draw_top_down(self, ax) -> None:
        """Draw the world around the vehicle (obstacles, lanes) into a Matplotlib axes, in metres
        (see :mod:`sims.render`). Default: nothing beyond the vehicle."""


def raster_of(spec: ObservationSpec, world: World) -> RasterSpec:
    """The simulator's raster for an observation spec of ``world`` (refusing another world's)."""
    if spec.world != world.name:
        raise ValueError(f"observation spec: world {spec.world!r}, this environment is {world.name!r}")
    return RasterSpec(size_px=spec.size_px, px_per_m=spec.px_per_m, ego_row=spec.ego_row)


class CarEnvironment(Environment):
    """An environment of a car with state [x, y, psi, v] and controls [a, delta]: its brakes stop it
    and do not drive it backwards, and a brake held at a standstill takes no effect."""

    def settle(self, state: np.ndarray) -> np.ndarray:
        return np.array([*state[:3], max(state[3], 0.0)])  # rounding only: effective_control stops it

    def effective_control(self, state: np.ndarray, control: np.ndarray) -> np.ndarray:
        # v' = a exactly: a braking that would pass 0 within the step is the deceleration that ends
        # the step at rest (0 at a standstill). Integrating the braking held would reverse the car
        # inside the step, before settle: a car held at a standstill crept back |a| * 0.05 m/s.
        if state[3] + control[0] * self.sim_dt >= 0.0:
            return control
        return np.array([-state[3] / self.sim_dt, *control[1:]])
