"""Rule-based driving expert: pure pursuit on the route's lane centre, speed control to the limit
(slower in curves), stops at red and (when it can) yellow lights; optional additive control noise
makes the demonstrations diverse and sub-optimal (the paper adds noise to Roach)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .driving import DrivingEnvironment
from .geometry import polyline_arclength, resample_polyline, wrap_angle
from .simulator import Decision


@dataclass(frozen=True)
class DriverConfig:
    lookahead_min_m: float = 4.0
    lookahead_time_s: float = 0.7  # look-ahead grows with speed
    max_lateral_acceleration: float = 2.0  # m/s^2, sets the speed in curves
    stop_deceleration: float = 3.0  # m/s^2, the braking profile towards a stop line
    stop_margin_m: float = 1.0  # the front circle halts this far before the line
    speed_gain: float = 1.5  # 1/s
    acceleration_noise: float = 0.0  # m/s^2, standard deviation of the additive noise
    steering_noise: float = 0.0  # rad
    noise_time_constant_s: float = 0.5  # the noise is an Ornstein-Uhlenbeck process
    seed: int = 0


NOISY_DRIVER = DriverConfig(acceleration_noise=0.8, steering_noise=0.04)
# Hashed into the driving data sets' keys: a change of the driver's behaviour is a new revision,
# so no data set it recorded before is reused. 2: no crawl towards a red light ahead.
DRIVER_REVISION = 2


class RuleBasedDriver:
    """A :class:`~sims.simulator.Controller` for :class:`DrivingEnvironment`."""

    name = "driver"

    def __init__(self, config: DriverConfig = DriverConfig()):
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._noise = np.zeros(2)

    def reset(self, env: DrivingEnvironment) -> None:
        self._rng = np.random.default_rng(self.config.seed)
        self._noise = np.zeros(2)

    def act(self, env: DrivingEnvironment, state, previous_control, time_s):
        c, world = self.config, env.world
        v = max(float(state[3]), 0.0)
        route, s = env.route, env.arclength
        lookahead = c.lookahead_min_m + c.lookahead_time_s * v
        target = resample_polyline(route.centreline, s + lookahead, 0.0, 1)[0]
        alpha = wrap_angle(np.arctan2(target[1] - state[1], target[0] - state[0]) - state[2])
        wheelbase = world.vehicle.front_axle_to_centre + world.vehicle.rear_axle_to_centre
        steering = float(np.arctan2(2.0 * wheelbase * np.sin(alpha), lookahead))
        target_speed = min(world.speed_limit, self._curve_speed(route.centreline, s, v))
        stop = self._stop_to_make(env, state, time_s)
        if stop is not None:
            front = max(world.footprint.offsets) + world.footprint.radius
            room = max(stop[0] - s - front - c.stop_margin_m, 0.0)
            target_speed = min(target_speed, np.sqrt(2.0 * c.stop_deceleration * room))
        acceleration = c.speed_gain * (target_speed - v)
        # Above the braking profile, brake hard enough to make the line whatever the gain. (Applied
        # below it too, this made the car crawl at whatever speed it had towards every red light
        # within sight: 0.4 m/s for the first seconds of a route that starts facing one.)
        if stop is not None and v > max(target_speed, 0.1):
            room = max(stop[0] - s - max(world.footprint.offsets) - world.footprint.radius - 0.3, 0.05)
            acceleration = min(acceleration, -(v**2) / (2.0 * room))
        control = np.array([acceleration, steering]) + self._next_noise(env.sim_dt)
        return Decision(control)

    def _stop_to_make(self, env: DrivingEnvironment, state: np.ndarray, time_s: float) -> tuple[float, np.ndarray] | None:
        """The line to stop at: the next light's when red, or yellow and stopping at the NLP's
        yellow deceleration is possible (a driver who went on at yellow keeps going)."""
        light = env.next_light(time_s)
        if light is None:
            return None
        s_line, points, colour = light
        if colour == "red":
            return s_line, points
        if colour == "yellow":
            room = s_line - env.arclength - max(env.world.footprint.offsets) - env.world.footprint.radius
            if room >= state[3] ** 2 / (2 * env.config.yellow_deceleration):
                return s_line, points
        return None

    def _curve_speed(self, centreline: np.ndarray, s: float, v: float) -> float:
        """Speed that keeps the lateral acceleration in bounds over the braking distance ahead."""
        horizon = max(20.0, v**2 / (2 * self.config.stop_deceleration) + 10.0)
        ahead = resample_polyline(centreline, s, horizon, 16)
        heading = np.unwrap(np.arctan2(*np.diff(ahead, axis=0)[:, ::-1].T))
        spacing = polyline_arclength(ahead)[-1] / (len(ahead) - 1)
        curvature = np.max(np.abs(np.diff(heading))) / max(spacing, 1e-6) if len(heading) > 1 else 0.0
        return float(np.sqrt(self.config.max_lateral_acceleration / max(curvature, 1e-6)))

    def _next_noise(self, dt: float) -> np.ndarray:
        c = self.config
        scale = np.array([c.acceleration_noise, c.steering_noise])
        if not np.any(scale):
            return np.zeros(2)
        decay = np.exp(-dt / c.noise_time_constant_s)
        self._noise = decay * self._noise + np.sqrt(1 - decay**2) * scale * self._rng.normal(size=2)
        return self._noise
