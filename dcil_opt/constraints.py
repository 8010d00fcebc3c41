"""Inequality constraint groups g(y, p) <= 0, each written once for every backend.

A group evaluates on a whole trajectory at once and returns ``(..., size)`` values, non-positive
where satisfied. Control groups cover k = 0..H-1, state groups k = 1..H: x_0 is fixed to the
measured state by h, so a row on it could only turn measurement noise (a speed 1 cm/s over the
limit) into infeasibility. A start far outside the feasible set (the wrong lane) still makes the
hard problem infeasible, because no control brings x_1 back. Each group has a ``name`` (used in reports and slack weights) and a weight ``alpha``
(the paper's α, used by the soft loss and the correction, not by IPOPT).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Mapping

import math

from .geometry import SEGMENT_FIELDS, Footprint, signed_distance_to_candidates, signed_distance_to_line, signed_distance_to_polyline
from .ops import Array, ArrayOps
from .parameters import ParameterBlock


@dataclass(frozen=True)
class Trajectory:
    """States ``(..., H + 1, n_x)`` and controls ``(..., H, n_u)`` of one or many plans."""

    states: Array
    controls: Array

    def future_state(self, index: int) -> Array:
        """One state component over k = 1..H (what state groups constrain): ``(..., H, 1)``."""
        return self.states[..., 1:, index : index + 1]


class ConstraintGroup(ABC):
    """A named block of inequalities ``g <= 0`` over the horizon."""

    name: str
    alpha: float

    def parameter_blocks(self) -> tuple[ParameterBlock, ...]:
        """The blocks of p this group reads."""
        return ()

    @abstractmethod
    def labels(self, horizon: int) -> list[str]:
        """One human-readable label per inequality, in evaluation order."""

    def size(self, horizon: int) -> int:
        return len(self.labels(horizon))

    @abstractmethod
    def evaluate(self, trajectory: Trajectory, params: Mapping[str, Array], ops: ArrayOps) -> Array:
        """Constraint values ``(..., size)``; feasible where ``<= 0``."""


def _check_interval(owner: str, lower: float, upper: float) -> None:
    if not (math.isfinite(lower) and math.isfinite(upper) and lower <= upper):
        raise ValueError(f"{owner}: bounds must be finite with lower <= upper, got [{lower}, {upper}]")


def _box(values: Array, lower: Array | float, upper: Array | float, ops: ArrayOps) -> Array:
    """``[v - upper, lower - v]`` on a new last axis, so the pair per value stays together."""
    return ops.stack([values - upper, lower - values], axis=-1)


def _check_intervals(name: str, components: tuple[str, ...], lower: tuple, upper: tuple) -> None:
    for component, lo, hi in zip(components, lower, upper, strict=True):
        _check_interval(f"{name}.{component}", lo, hi)


def _per_control_labels(name: str, controls: tuple[str, ...], horizon: int) -> list[str]:
    return [
        f"{name}[k={k}].{control}.{side}"
        for k in range(horizon)
        for control in controls
        for side in ("upper", "lower")
    ]


def control_rates(trajectory: Trajectory, previous_control: Array, dt: float, ops: ArrayOps) -> Array:
    """``(u_k - u_{k-1}) / dt`` for k = 0..H-1, with u_{-1} the measured previous control."""
    sequence = ops.concatenate([previous_control[..., None, :], trajectory.controls], axis=-2)
    return (sequence[..., 1:, :] - sequence[..., :-1, :]) / dt


def _box_per_component(
    values: Array, lower: tuple[float, ...], upper: tuple[float, ...], ops: ArrayOps
) -> Array:
    """:func:`_box` with one (lower, upper) pair per component of the last axis: ``(..., n, 2)``."""
    pairs = [_box(values[..., j : j + 1], lo, hi, ops) for j, (lo, hi) in enumerate(zip(lower, upper))]
    return ops.concatenate(pairs, axis=-2)


@dataclass(frozen=True)
class ControlBounds(ConstraintGroup):
    """lower_j <= u_{k,j} <= upper_j for every control j (units of the controls)."""

    control_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    name: str = "control_bounds"
    alpha: float = 1.0

    def __post_init__(self) -> None:
        _check_intervals(self.name, self.control_names, self.lower, self.upper)

    def labels(self, horizon):
        return _per_control_labels(self.name, self.control_names, horizon)

    def evaluate(self, trajectory, params, ops):
        values = _box_per_component(trajectory.controls, self.lower, self.upper, ops)
        return ops.flatten_trailing(values, 3)


@dataclass(frozen=True)
class ControlRateBounds(ConstraintGroup):
    """lower_j <= (u_{k,j} - u_{k-1,j}) / dt <= upper_j; k = 0 uses the measured previous control.

    Bounds are in control units per second (m/s^2 and rad/s^2 for the unicycle).
    """

    control_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    dt: float
    name: str = "control_rate_bounds"
    alpha: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"{self.name}.dt must be > 0 s, got {self.dt}")
        _check_intervals(self.name, self.control_names, self.lower, self.upper)

    def labels(self, horizon):
        return _per_control_labels(self.name, self.control_names, horizon)

    def evaluate(self, trajectory, params, ops):
        rates = control_rates(trajectory, params["previous_control"], self.dt, ops)
        return ops.flatten_trailing(_box_per_component(rates, self.lower, self.upper, ops), 3)


@dataclass(frozen=True)
class StateBound:
    """Bounds of one state component; ``upper`` may name a ``(1,)`` parameter block instead."""

    state_name: str
    state_index: int
    lower: float
    upper: float | str


@dataclass(frozen=True)
class StateBounds(ConstraintGroup):
    """lower <= x_{k,i} <= upper for k = 1..H (e.g. the speed 0 <= v <= v_max)."""

    bounds: tuple[StateBound, ...]
    name: str = "state_bounds"
    alpha: float = 1.0

    def parameter_blocks(self):
        return tuple(
            ParameterBlock(bound.upper, (1,), f"upper bound of {bound.state_name}")
            for bound in self.bounds
            if isinstance(bound.upper, str)
        )

    def labels(self, horizon):
        return [
            f"{self.name}[k={k}].{bound.state_name}.{side}"
            for k in range(1, horizon + 1)
            for bound in self.bounds
            for side in ("upper", "lower")
        ]

    def evaluate(self, trajectory, params, ops):
        per_bound = []
        for bound in self.bounds:
            upper = params[bound.upper][..., None, :] if isinstance(bound.upper, str) else bound.upper
            per_bound.append(_box(trajectory.future_state(bound.state_index), bound.lower, upper, ops))
        return ops.flatten_trailing(ops.concatenate(per_bound, axis=-2), 3)


@dataclass(frozen=True)
class ObstacleClearance(ConstraintGroup):
    """Every footprint circle keeps ``radius + r_j + margin`` (m) from every circular obstacle j.

    p holds a fixed number of obstacles ``[c_x, c_y, r]``; unused slots are padded with far-away
    zero-radius dummies by the world.
    """

    footprint: Footprint
    n_obstacles: int
    margin: float = 0.1
    name: str = "obstacles"
    alpha: float = 1.0

    def parameter_blocks(self):
        return (ParameterBlock("obstacles", (self.n_obstacles, 3), "circles [x m, y m, radius m]"),)

    def labels(self, horizon):
        return [
            f"{self.name}[k={k}].circle{i}.obstacle{j}"
            for k in range(1, horizon + 1)
            for i in range(len(self.footprint.offsets))
            for j in range(self.n_obstacles)
        ]

    def evaluate(self, trajectory, params, ops):
        cx, cy = self.footprint.centres(trajectory.future_state(0), trajectory.future_state(1), trajectory.future_state(2), ops)
        obstacles = params["obstacles"][..., None, None, :, :]
        distance = ops.hypot(cx[..., None] - obstacles[..., 0], cy[..., None] - obstacles[..., 1])
        required = self.footprint.radius + obstacles[..., 2] + self.margin
        return ops.flatten_trailing(required - distance, 3)


@dataclass(frozen=True)
class LaneCorridor(ConstraintGroup):
    """Every footprint circle stays inside the lane: its signed distance to the left boundary
    (inside = right of it) and to the right boundary (inside = left of it) is >= the circle radius.

    Boundaries are polylines of ``n_segments`` segments, oriented along the driving direction.
    With ``candidates`` > 0 (and the ``horizon``) each circle's closest segment is searched among
    that many candidate segments per boundary, given in p (block ``lane_corridor_candidates``, see
    :func:`~dcil_opt.geometry.signed_distance_to_candidates`) instead of among all of them.
    """

    footprint: Footprint
    n_segments: int
    name: str = "lane_corridor"
    alpha: float = 1.0
    candidates: int = 0
    horizon: int = 0

    def __post_init__(self) -> None:
        if self.candidates and not (1 <= self.candidates <= self.n_segments and self.horizon >= 1):
            raise ValueError(f"{self.name}: candidates must be 1..n_segments ({self.n_segments}) with a horizon "
                             f">= 1, got {self.candidates} and {self.horizon}")

    def parameter_blocks(self):
        shape = (self.n_segments + 1, 2)
        blocks = (
            ParameterBlock("lane_left", shape, "left lane boundary polyline [x m, y m]"),
            ParameterBlock("lane_right", shape, "right lane boundary polyline [x m, y m]"),
        )
        if not self.candidates:
            return blocks
        points = self.horizon * len(self.footprint.offsets)
        return blocks + (ParameterBlock(
            "lane_corridor_candidates", (2, points, self.candidates, len(SEGMENT_FIELDS)),
            "per boundary (left, right) and footprint circle (k = 1..H, circle), its candidate segments"),)

    def labels(self, horizon):
        return [
            f"{self.name}[k={k}].circle{i}.{side}"
            for k in range(1, horizon + 1)
            for i in range(len(self.footprint.offsets))
            for side in ("left", "right")
        ]

    def evaluate(self, trajectory, params, ops):
        cx, cy = self.footprint.centres(trajectory.future_state(0), trajectory.future_state(1), trajectory.future_state(2), ops)
        px, py = ops.flatten_trailing(cx, 2), ops.flatten_trailing(cy, 2)
        # Both boundaries in one call, on a new axis of polylines: half the array operations (the
        # training-time correction differentiates this group twice per step, op by op).
        if self.candidates:
            distance = signed_distance_to_candidates(px[..., None, :], py[..., None, :],
                                                     params["lane_corridor_candidates"], ops)
        else:
            boundaries = ops.stack([params["lane_left"], params["lane_right"]], axis=-3)
            distance = signed_distance_to_polyline(px[..., None, :], py[..., None, :], boundaries, ops)
        # Inside the lane is right of the left boundary (distance < 0) and left of the right one.
        values = ops.stack([self.footprint.radius + distance[..., 0, :], self.footprint.radius - distance[..., 1, :]])
        return ops.flatten_trailing(values, 2)


@dataclass(frozen=True)
class StopLine(ConstraintGroup):
    """The front footprint circle stays before the stop line: signed distance >= radius.

    The line ``[[x1, y1], [x2, y2]]`` is oriented so that the permitted side is on its left,
    i.e. seen from an approaching driver the first point is on the right. When no light demands a
    stop, the world places the line far ahead (the constraint count stays fixed).

    With ``speed_index`` set, one more row asks that the last planned state can still stop in
    front of the line at ``braking_deceleration`` (m/s^2): ``radius + v_H^2 / (2 b) <= distance``.
    Without it a finite horizon happily ends at full speed just before the line.
    """

    footprint: Footprint
    speed_index: int | None = None
    braking_deceleration: float = 8.0  # m/s^2
    name: str = "stop_line"
    alpha: float = 2.0

    def __post_init__(self) -> None:
        if not self.braking_deceleration > 0:
            raise ValueError(f"{self.name}.braking_deceleration must be > 0 m/s^2, got {self.braking_deceleration}")

    def parameter_blocks(self):
        return (ParameterBlock("stop_line", (2, 2), "stop line end points [x m, y m]"),)

    def labels(self, horizon):
        labels = [f"{self.name}[k={k}].front_circle" for k in range(1, horizon + 1)]
        if self.speed_index is not None:
            labels.append(f"{self.name}[k={horizon}].stopping_distance")
        return labels

    def evaluate(self, trajectory, params, ops):
        front = max(self.footprint.offsets)
        heading = trajectory.future_state(2)
        fx = trajectory.future_state(0) + front * ops.cos(heading)
        fy = trajectory.future_state(1) + front * ops.sin(heading)
        distance = signed_distance_to_line(fx, fy, params["stop_line"][..., None, :, :], ops)
        values = self.footprint.radius - distance
        if self.speed_index is not None:
            speed = trajectory.future_state(self.speed_index)[..., -1:, :]
            stopping = speed * speed / (2.0 * self.braking_deceleration)
            values = ops.concatenate([values, values[..., -1:, :] + stopping], axis=-2)
        return ops.flatten_trailing(values, 2)
