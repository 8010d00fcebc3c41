"""Dynamic Window Approach expert for the robot world (Fox et al. 1997), vectorised with NumPy.

Parameters default to PythonRobotics' DWA (max speed 1 m/s, min speed -0.5 m/s, yaw rate 40 deg/s,
acceleration 0.2 m/s^2, yaw acceleration 40 deg/s^2, dt 0.1 s, 3 s prediction, gains goal 0.15 /
speed 1 / obstacle 1). Obstacles are circles: clearance is measured to their surface, and a
candidate is rejected when it comes closer than the robot radius plus the NLP's safety margin, so
demonstrations satisfy the constraints the planners are held to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import wrap_angle
from .robot import RobotEnvironment
from .simulator import Decision


@dataclass(frozen=True)
class DwaConfig:
    max_speed: float = 1.0  # m/s
    min_speed: float = -0.5  # m/s
    max_yaw_rate: float = math.radians(40.0)  # rad/s
    max_accel: float = 0.2  # m/s^2
    max_delta_yaw_rate: float = math.radians(40.0)  # rad/s^2
    v_resolution: float = 0.01  # m/s
    yaw_rate_resolution: float = math.radians(0.1)  # rad/s
    dt: float = 0.1  # s
    predict_time: float = 3.0  # s
    to_goal_cost_gain: float = 0.15
    speed_cost_gain: float = 1.0
    obstacle_cost_gain: float = 1.0
    stuck_speed: float = 0.05  # m/s: slower than this for stuck_time_s means stuck ...
    stuck_time_s: float = 2.0
    escape_time_s: float = 3.0  # ... and the robot then turns in place this long


class DwaExpert:
    """A :class:`~sims.simulator.Controller` that picks (v, omega) by the dynamic window."""

    name = "dwa"

    def __init__(self, config: DwaConfig = DwaConfig()):
        self.config = config
        self._slow_since: float | None = None
        self._escape_until = -np.inf

    def reset(self, env: RobotEnvironment) -> None:
        self._slow_since, self._escape_until = None, -np.inf

    def act(self, env: RobotEnvironment, state, previous_control, time_s):
        c = self.config
        # PythonRobotics turns in place when the window's best speed is ~0; with the robot's
        # yaw-acceleration limit a single-step turn does nothing, so the turn lasts escape_time_s.
        if time_s < self._escape_until:
            return Decision(np.array([0.0, -c.max_yaw_rate]))
        slow = abs(previous_control[0]) < c.stuck_speed
        self._slow_since = (self._slow_since if self._slow_since is not None else time_s) if slow else None
        if self._slow_since is not None and time_s - self._slow_since >= c.stuck_time_s:
            self._escape_until, self._slow_since = time_s + c.escape_time_s, None
            return Decision(np.array([0.0, -c.max_yaw_rate]))
        return Decision(self.choose(state, previous_control, env))

    def choose(self, state: np.ndarray, control: np.ndarray, env: RobotEnvironment) -> np.ndarray:
        c = self.config
        v, omega = float(control[0]), float(control[1])
        speeds = np.arange(max(c.min_speed, v - c.max_accel * c.dt),
                           min(c.max_speed, v + c.max_accel * c.dt) + 1e-9, c.v_resolution)
        yaw_rates = np.arange(max(-c.max_yaw_rate, omega - c.max_delta_yaw_rate * c.dt),
                              min(c.max_yaw_rate, omega + c.max_delta_yaw_rate * c.dt) + 1e-9, c.yaw_rate_resolution)
        vv, ww = (a.ravel() for a in np.meshgrid(speeds, yaw_rates, indexing="ij"))
        x, y, phi = self._predict(state, vv, ww)
        goal = env.episode.goal
        goal_angle = np.arctan2(goal[1] - y[:, -1], goal[0] - x[:, -1])
        obstacle_cost, stopping_room = self._obstacle_terms(x, y, vv, env)
        cost = (c.to_goal_cost_gain * np.abs(wrap_angle(goal_angle - phi[:, -1]))
                + c.speed_cost_gain * (c.max_speed - vv)
                + c.obstacle_cost_gain * obstacle_cost)
        best = int(np.argmin(cost))
        if not np.isfinite(cost[best]):
            # Nothing admissible: take the arc that leaves the most room, slowest first.
            best = int(np.lexsort((np.abs(vv), -stopping_room))[0])
            return np.array([vv[best], ww[best]])
        return np.array([vv[best], ww[best]])

    def _predict(self, state, vv, ww):
        c = self.config
        n = int(round(c.predict_time / c.dt))
        # Constant (v, omega) arcs, integrated like PythonRobotics (heading first, then position).
        phi = state[2] + ww[:, None] * c.dt * np.arange(1, n + 1)[None]
        x = state[0] + np.cumsum(vv[:, None] * np.cos(phi) * c.dt, axis=1)
        y = state[1] + np.cumsum(vv[:, None] * np.sin(phi) * c.dt, axis=1)
        return x, y, phi

    def _obstacle_terms(self, x, y, vv, env: RobotEnvironment) -> tuple[np.ndarray, np.ndarray]:
        """Obstacle cost 1 / clearance, infinite for inadmissible arcs (Fox et al.: the robot must
        be able to stop, at max_accel, before the first collision along the arc), and the distance
        travelled along each arc before that collision (m)."""
        c, world = self.config, env.world
        n = x.shape[1]
        obstacles = env.episode.obstacles
        reach = obstacles[:, 2] + c.max_speed * c.predict_time + 2 * world.robot_radius if obstacles.size else None
        near = obstacles[np.hypot(*(obstacles[:, :2] - [x[0, 0], y[0, 0]]).T) < reach] if obstacles.size else obstacles
        if near.size == 0:
            return np.zeros(x.shape[0]), np.full(x.shape[0], np.inf)
        surface = (np.hypot(x[..., None] - near[:, 0], y[..., None] - near[:, 1]) - near[:, 2]).min(axis=2)
        hits = surface <= world.robot_radius + world.obstacle_margin
        first_hit = np.where(hits.any(axis=1), hits.argmax(axis=1), n)
        room = np.abs(vv) * c.dt * first_hit  # the last step before the hit is still free
        braking = vv**2 / (2 * c.max_accel) + np.abs(vv) * c.dt
        admissible = (first_hit == n) | (braking <= room)
        clearance = np.maximum(surface.min(axis=1) - world.robot_radius, 1e-3)
        return np.where(admissible, 1.0 / clearance, np.inf), np.where(first_hit == n, np.inf, room)
