"""Gymnasium wrappers of both worlds: observation = raster + measurement, action = control.

Registered on ``import sims`` as ``dcil/RobotNavigation-v0`` and ``dcil/Driving-v0``. Each
``reset(seed=...)`` draws a new seeded episode (robot) or route (driving); a step applies the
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

from .driving import DrivingEnvironment, DrivingEpisode
from .environment import Environment, Outcome, StepRecord
from .robot import RobotEnvironment, RobotEpisodeConfig, generate_robot_episode
from .render import render_frame
from .simulator import rk4_step

COLLISION_PENALTY = 10.0
INTEGRATION_DT = 0.025  # s, as the simulator's default


class _WorldEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # one frame per 0.1 s simulator step
    view_m = 30.0  # side of the rendered window

    def __init__(self, image_space: spaces.Box, measurement_low: np.ndarray, measurement_high: np.ndarray,
                 low: np.ndarray, high: np.ndarray, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            "image": image_space,
            "measurement": spaces.Box(measurement_low.astype(np.float32), measurement_high.astype(np.float32),
                                      dtype=np.float32),
        })
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._env: Environment | None = None
        self._history: list[StepRecord] = []

    def _new_environment(self) -> Environment:
        raise NotImplementedError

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
        next_state = env.settle(rk4_step(env.world.dynamics, self._state, control, env.sim_dt, INTEGRATION_DT))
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


class RobotNavigationEnv(_WorldEnv):
    """The robot world: occupancy raster (1, 128, 128) in [0, 1] and [v, omega, d_goal, theta_goal]."""

    def __init__(self, episode_config: RobotEpisodeConfig = RobotEpisodeConfig(), render_mode: str | None = None):
        self.episode_config = episode_config
        probe = RobotEnvironment(generate_robot_episode(0, episode_config))
        size = probe.config.raster.size_px
        world = probe.world
        low = np.array([world.speed_bounds[0], world.yaw_rate_bounds[0]])
        high = np.array([world.speed_bounds[1], world.yaw_rate_bounds[1]])
        reach = 2.0 * episode_config.arena_size  # m, farther than any goal can be
        super().__init__(spaces.Box(0.0, 1.0, (1, size, size), np.float32),
                         np.array([low[0], low[1], 0.0, -np.pi]), np.array([high[0], high[1], reach, np.pi]),
                         low, high, render_mode)

    def _new_environment(self) -> Environment:
        seed = int(self.np_random.integers(2**31 - 1))
        return RobotEnvironment(generate_robot_episode(seed, self.episode_config))


class DrivingEnv(_WorldEnv):
    """The driving world: BEV raster (3, 192, 192) uint8 and [v_x, v_y, a_x, a_y, v_limit]."""

    view_m = 50.0  # the car sees farther ahead

    def __init__(self, town_family: str = "train", town_seed: int = 0, route_length_m: float = 200.0,
                 render_mode: str | None = None):
        self.town_family, self.town_seed, self.route_length_m = town_family, town_seed, route_length_m
        probe = DrivingEnvironment(DrivingEpisode(town_family, town_seed, 0, route_length_m))
        size = probe.config.raster.size_px
        world = probe.world
        low = np.array([world.acceleration_bounds[0], world.steering_bounds[0]])
        high = np.array([world.acceleration_bounds[1], world.steering_bounds[1]])
        v, a = 2.0 * world.speed_limit, 50.0  # m/s and m/s^2 beyond anything the car reaches
        super().__init__(spaces.Box(0, 255, (3, size, size), np.uint8),
                         np.array([-v, -v, -a, -a, 0.0]), np.array([v, v, a, a, v]), low, high, render_mode)

    def _new_environment(self) -> Environment:
        route_seed = int(self.np_random.integers(2**31 - 1))
        return DrivingEnvironment(DrivingEpisode(self.town_family, self.town_seed, route_seed, self.route_length_m))


ENVIRONMENT_IDS = {"dcil/RobotNavigation-v0": RobotNavigationEnv, "dcil/Driving-v0": DrivingEnv}


def register_environments() -> None:
    """Register both environments with gymnasium (idempotent)."""
    for env_id, cls in ENVIRONMENT_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{cls.__module__}:{cls.__name__}", max_episode_steps=3000)
