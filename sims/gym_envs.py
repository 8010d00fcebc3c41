"""Gymnasium wrappers of every world: observation = raster + measurement, action = control.

One :class:`WorldEnv` per world of the registry, registered on ``import sims`` as
``dcil/GYM_ID-v0`` (``dcil/RobotNavigation-v0``, ``dcil/Driving-v0``, ``dcil/Parking-v0``). Each
``reset(seed=...)`` draws a new seeded episode from the world's suite; a step applies the
action for one simulator step through the same saturation and RK4 kinematics as the closed loop.
Reward: progress along the task (m) minus 10 on a collision; ``terminated`` on goal or collision,
``truncated`` on timeout, blocked or route deviation. ``render_mode="rgb_array"`` makes ``render()``
return a top-down RGB frame (:func:`sims.render.render_frame`: the obstacles or the lane, the path
driven and the footprint), so gymnasium's render wrappers work.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .environment import Environment, Outcome, StepRecord
from .render import render_frame
from .simulator import advance
from .worlds import SIM_WORLDS, sim_world

COLLISION_PENALTY = 10.0
INTEGRATION_DT = 0.025  # s, as the simulator's default


class WorldEnv(gym.Env):
    """One world of :data:`sims.worlds.SIM_WORLDS` as a gymnasium environment; ``options`` are the
    world's episode options (:meth:`~sims.world_suite.SimWorld.gym_environment`)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # one frame per 0.1 s simulator step

    def __init__(self, world: str, render_mode: str | None = None, **options: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.suite, self.options, self.render_mode = sim_world(world), options, render_mode
        self.view_m = self.suite.animation_view_m  # side of the rendered window
        probe = self.suite.gym_environment(0, **options)
        size, (low_value, high_value) = probe.default_observation().size_px, probe.world.image_value_range
        image_type = np.uint8 if high_value > 1.0 else np.float32
        measurement_low, measurement_high = self.suite.measurement_bounds(**options)
        low, high = self.suite.action_bounds()
        self.observation_space = spaces.Dict({
            "image": spaces.Box(low_value, high_value, (probe.world.image_channels, size, size), image_type),
            "measurement": spaces.Box(measurement_low.astype(np.float32), measurement_high.astype(np.float32),
                                      dtype=np.float32),
        })
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._env: Environment | None = None
        self._history: list[StepRecord] = []

    def _new_environment(self) -> Environment:
        return self.suite.gym_environment(int(self.np_random.integers(2**31 - 1)), **self.options)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._env = self._new_environment()
        self._state = self._env.initial_state()
        self._control = self._env.initial_control()
        self._time, self._history = 0.0, []
        return self._observation(), {"episode_id": self._env.episode_id}

    def step(self, action):
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        env = self._env
        control = env.saturate(np.asarray(action, float), self._control)
        next_state = advance(env, self._state, control, INTEGRATION_DT)
        events, progress = env.judge(self._state, next_state, self._time + env.sim_dt)
        previous_progress = self._history[-1].progress_m if self._history else 0.0
        self._history.append(StepRecord(self._time, self._state, control, events=events, progress_m=progress))
        self._state, self._control, self._time = next_state, control, self._time + env.sim_dt
        outcome = env.outcome(next_state, self._time, self._history)
        reward = progress - previous_progress
        collided = outcome is Outcome.COLLISION
        if collided:
            reward -= COLLISION_PENALTY
        terminated = outcome in (Outcome.GOAL, Outcome.COLLISION)
        truncated = outcome is not None and not terminated
        info = {"events": list(events), "outcome": None if outcome is None else outcome.value}
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """A top-down RGB frame ``(400, 400, 3)`` uint8 of the current state (``rgb_array`` mode)."""
        if self.render_mode is None or self._env is None:
            return None
        path = np.array([step.state for step in self._history] + [self._state])
        return render_frame(self._env, self._state, path, view_m=self.view_m)

    def _observation(self) -> dict[str, np.ndarray]:
        instance = self._env.instance(self._state, self._control, self._time, observe=self._env.default_observation())
        image = instance.observation.image.astype(self.observation_space["image"].dtype)
        return {"image": image, "measurement": instance.observation.measurement.astype(np.float32)}


ENVIRONMENT_IDS = {f"dcil/{suite.gym_id}-v0": name for name, suite in SIM_WORLDS.items()}


def register_environments() -> None:
    """Register every world's environment with gymnasium (idempotent)."""
    for env_id, world in ENVIRONMENT_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{WorldEnv.__module__}:{WorldEnv.__name__}",
                         kwargs={"world": world}, max_episode_steps=3000)
