"""Trackers: turn a planned state sequence into the control applied now (docs/design.md §3).

Every method is tracked from its planned *states* (the IL baseline predicts no consistent
controls), so the comparison between planners is fair.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar, Protocol

import numpy as np

from dcil_opt import KinematicBicycle

from .geometry import wrap_angle


class Tracker(Protocol):
    def reset(self) -> None: ...

    def control(self, plan_states: np.ndarray, plan_dt: float, elapsed_s: float,
                state: np.ndarray, sim_dt: float) -> np.ndarray:
        """The control for ``state``, ``elapsed_s`` after the plan was made."""
        ...


def tracker_settings(tracker: Tracker) -> dict[str, Any]:
    """A tracker's type and its constructor settings (gains, look-aheads; not its loop state), and
    its ``revision`` from the first change of its behaviour on: what a cache key and a study's
    config record of the closed loop's tracker."""
    settings = asdict(tracker)  # type: ignore[call-overload]
    revision = getattr(tracker, "revision", 0)
    return {"type": type(tracker).__name__, **({"revision": revision} if revision else {}),
            **{f.name: settings[f.name] for f in fields(tracker) if f.init}}


def _segment(plan_states: np.ndarray, plan_dt: float, elapsed_s: float) -> int:
    return int(np.clip(np.floor(elapsed_s / plan_dt + 1e-9), 0, len(plan_states) - 2))


@dataclass
class UnicycleFlatnessTracker:
    """v and omega from the planned positions (the unicycle is flat in x, y).

    On segment k the path direction is theta_k = atan2(dy_k, dx_k) (flipped when the plan backs
    up), v = +-|dp_k| / dt and omega = wrap(theta_{k+1} - theta_k) / dt, plus an optional heading
    feedback ``heading_gain * wrap(theta_k - phi)``. For a dynamically consistent plan this returns
    exactly its planned controls.
    """

    heading_gain: float = 0.0  # 1/s
    standstill: float = 1e-6  # m per step below which the planned heading is used

    def reset(self) -> None:
        pass

    def control(self, plan_states, plan_dt, elapsed_s, state, sim_dt):
        k = _segment(plan_states, plan_dt, elapsed_s)
        theta_k, signed_step = self._direction(plan_states, k, state[2])
        theta_next = self._direction(plan_states, k + 1, theta_k)[0] if k + 2 < len(plan_states) else theta_k
        omega = wrap_angle(theta_next - theta_k) / plan_dt + self.heading_gain * wrap_angle(theta_k - state[2])
        return np.array([signed_step / plan_dt, float(omega)])

    def _direction(self, plan_states: np.ndarray, k: int, reference_heading: float) -> tuple[float, float]:
        """Direction of travel (rad) on segment k and its signed length (m)."""
        delta = plan_states[k + 1, :2] - plan_states[k, :2]
        distance = float(np.hypot(*delta))
        if distance < self.standstill:
            return float(plan_states[k + 1, 2]), 0.0
        theta = float(np.arctan2(delta[1], delta[0]))
        if abs(wrap_angle(theta - reference_heading)) > np.pi / 2:  # the plan backs up
            return float(wrap_angle(theta + np.pi)), -distance
        return theta, distance


@dataclass
class PidGains:
    kp: float
    ki: float = 0.0
    kd: float = 0.0


@dataclass
class VehiclePidTracker:
    """Two PID loops on the planned states: speed (-> a) and heading to a look-ahead point (-> delta).

    The speed target is the planned speed ``speed_lookahead_s`` ahead; the lateral loop steers
    towards the planned position ``lookahead_min_m + lookahead_time_s * v`` ahead along the plan,
    on top of a feed-forward steering angle that reproduces the plan's yaw rate through the
    kinematic bicycle (without it a PID lags in every curve).
    """

    # 1: a plan shorter than the look-ahead whose last step backs up is extended along its final
    # heading, not backwards (see _lookahead_point).
    revision: ClassVar[int] = 1
    vehicle: KinematicBicycle = field(default_factory=KinematicBicycle)
    longitudinal: PidGains = field(default_factory=lambda: PidGains(kp=2.0, ki=0.1, kd=0.0))
    lateral: PidGains = field(default_factory=lambda: PidGains(kp=0.8, ki=0.0, kd=0.05))
    speed_lookahead_s: float = 0.3
    lookahead_min_m: float = 3.0
    lookahead_time_s: float = 0.4
    # Add the plan's own acceleration on the current segment to the speed loop's command. Without
    # it the proportional loop applies about kp * speed_lookahead_s = 0.6 of a planned braking.
    # Use it with speed_lookahead_s = 0: the loop then only corrects the error to the plan's speed
    # now (with a look-ahead as well, the two would add up to more than the plan's braking).
    acceleration_feedforward: bool = False
    _speed_integral: float = field(default=0.0, init=False, repr=False)
    _previous_heading_error: float | None = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        self._speed_integral, self._previous_heading_error = 0.0, None

    def control(self, plan_states, plan_dt, elapsed_s, state, sim_dt):
        times = np.arange(len(plan_states)) * plan_dt
        target_speed = float(np.interp(elapsed_s + self.speed_lookahead_s, times, plan_states[:, 3]))
        speed_error = target_speed - state[3]
        self._speed_integral = float(np.clip(self._speed_integral + speed_error * sim_dt, -5.0, 5.0))
        g = self.longitudinal
        acceleration = g.kp * speed_error + g.ki * self._speed_integral
        if self.acceleration_feedforward:
            k = _segment(plan_states, plan_dt, elapsed_s)
            acceleration += float(plan_states[k + 1, 3] - plan_states[k, 3]) / plan_dt
        target = self._lookahead_point(plan_states, state)
        heading_error = float(wrap_angle(np.arctan2(target[1] - state[1], target[0] - state[0]) - state[2]))
        derivative = 0.0 if self._previous_heading_error is None else (
            heading_error - self._previous_heading_error) / sim_dt
        self._previous_heading_error = heading_error
        steering = self._feedforward(plan_states, plan_dt, elapsed_s, state)
        steering += self.lateral.kp * heading_error + self.lateral.kd * derivative
        return np.array([acceleration, steering])

    def _feedforward(self, plan_states, plan_dt, elapsed_s, state) -> float:
        """Steering that gives the planned yaw rate at the current speed (inverse bicycle model)."""
        k = _segment(plan_states, plan_dt, elapsed_s)
        yaw_rate = float(wrap_angle(plan_states[k + 1, 2] - plan_states[k, 2])) / plan_dt
        speed = max(float(state[3]), 0.5)
        l_f, l_r = self.vehicle.front_axle_to_centre, self.vehicle.rear_axle_to_centre
        beta = np.arcsin(np.clip(yaw_rate * l_r / speed, -0.99, 0.99))
        return float(np.arctan(np.tan(beta) * (l_f + l_r) / l_r))

    def _lookahead_point(self, plan_states: np.ndarray, state: np.ndarray) -> np.ndarray:
        path = plan_states[:, :2]
        distance = self.lookahead_min_m + self.lookahead_time_s * max(float(state[3]), 0.0)
        from_ego = np.hypot(*(path - state[:2]).T)
        beyond = np.flatnonzero(from_ego >= distance)
        if beyond.size:
            return path[beyond[0]]
        # The plan is shorter than the look-ahead (the car stops): extend its last step, unless
        # that step does not go forward along the plan's final heading. A stopping learned plan's
        # last step can point backwards (a slightly negative final speed): extended, it put the
        # point behind the car, a heading error of ~pi and full lock (revision 0: DCIL left the
        # lane braking for red lights, at 1-3 m/s). The worlds' vehicles drive forward only.
        heading = np.array([np.cos(plan_states[-1, 2]), np.sin(plan_states[-1, 2])])
        step = path[-1] - path[-2]
        direction = step / np.hypot(*step) if float(step @ heading) > 1e-6 else heading
        return path[-1] + direction * (distance - from_ego[-1])
