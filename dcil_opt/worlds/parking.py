"""Parking world (docs/design.md §3): a kinematic car drives into a bay among axis-aligned boxes,
and every plan ends at rest.

It stresses the NLP where the other two worlds do not: the obstacles are boxes, so the clearance
is a piecewise-smooth signed distance with corners, not a distance between circles; and a
terminal-set row constrains the last state only (``|v_H| <= terminal_speed``: the car can always
stay where a plan leaves it, the classic way to make a receding-horizon plan safe).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..constraints import ConstraintGroup, ControlBounds, ControlRateBounds, StateBound, StateBounds, Trajectory
from ..dynamics import KinematicBicycle
from ..geometry import Footprint, into_frame
from ..limits import PARKING_LIMITS, check_structure
from ..ops import ArrayOps
from ..parameters import ParameterBlock
from ..transcription import TrajectoryNLP
from ..types import Observation, ProblemInstance
from ..validation import InstanceError, check_dataclass_fields, check_known_fields, read_rows, read_vector
from .base import COMMON_FIELDS, DUMMY_OBSTACLE_DISTANCE, World
from .car import CarBody

# The clearance's distance is sqrt(ex^2 + ey^2 + s^2) - s outside a box: exact to within s (m),
# and differentiable where the exact one is not (on the box's surface).
BOX_DISTANCE_SMOOTHING_M = 1e-3


def _absolute(x: Any, ops: ArrayOps) -> Any:
    return ops.maximum(x, -x)


def box_signed_distance(px: Any, py: Any, boxes: Any, ops: ArrayOps) -> Any:
    """Signed distance (m, negative inside) of points to axis-aligned boxes ``[..., 4]`` =
    ``[centre x, centre y, half-size x, half-size y]``; ``px``, ``py`` broadcast against
    ``boxes[..., 0]``."""
    ex = _absolute(px - boxes[..., 0], ops) - boxes[..., 2]
    ey = _absolute(py - boxes[..., 1], ops) - boxes[..., 3]
    s = BOX_DISTANCE_SMOOTHING_M
    outside = ops.sqrt(ops.relu(ex) * ops.relu(ex) + ops.relu(ey) * ops.relu(ey) + s * s) - s
    return outside + ops.minimum(ops.maximum(ex, ey), 0.0)


@dataclass(frozen=True)
class BoxClearance(ConstraintGroup):
    """Every footprint circle keeps ``radius + margin`` (m) from every box (signed distance of its
    centre). p holds a fixed number of boxes; unused slots are far-away boxes of size 0."""

    footprint: Footprint
    n_obstacles: int
    margin: float = 0.1
    name: str = "boxes"
    alpha: float = 1.0

    def parameter_blocks(self):
        return (ParameterBlock("boxes", (self.n_obstacles, 4),
                               "axis-aligned boxes [x m, y m, half-size along x m, half-size along y m]"),)

    def labels(self, horizon):
        return [f"{self.name}[k={k}].circle{i}.box{j}" for k in range(1, horizon + 1)
                for i in range(len(self.footprint.offsets)) for j in range(self.n_obstacles)]

    def evaluate(self, trajectory, params, ops):
        cx, cy = self.footprint.centres(trajectory.future_state(0), trajectory.future_state(1),
                                        trajectory.future_state(2), ops)
        boxes = params["boxes"][..., None, None, :, :]
        distance = box_signed_distance(cx[..., None], cy[..., None], boxes, ops)
        return ops.flatten_trailing(self.footprint.radius + self.margin - distance, 3)


@dataclass(frozen=True)
class TerminalSpeed(ConstraintGroup):
    """``-speed <= v_H <= speed`` (m/s): the plan ends (nearly) at rest, a terminal set the car can hold."""

    speed_index: int
    speed: float
    name: str = "terminal_speed"
    alpha: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"{self.name}.speed must be >= 0 m/s, got {self.speed!r}")

    def labels(self, horizon):
        return [f"{self.name}[k={horizon}].v.upper", f"{self.name}[k={horizon}].v.lower"]

    def evaluate(self, trajectory, params, ops):
        v = trajectory.states[..., -1:, self.speed_index:self.speed_index + 1]
        return ops.flatten_trailing(ops.stack([v - self.speed, -self.speed - v], axis=-1), 3)


def compact_car() -> KinematicBicycle:
    return KinematicBicycle(length=4.0, width=1.8, front_axle_to_centre=1.25, rear_axle_to_centre=1.25)


@dataclass(frozen=True)
class ParkingWorld(CarBody, World):
    """Structure of the parking NLP: a compact car, H = 15 steps of 0.2 s, four boxes."""

    name: ClassVar[str] = "parking"
    measurement_names: ClassVar[tuple[str, ...]] = ("v", "goal_forward", "goal_left", "goal_heading")
    image_channels: ClassVar[int] = 1  # binary occupancy of the boxes
    image_value_range: ClassVar[tuple[float, float]] = (0.0, 1.0)

    horizon: int = 15
    dt: float = 0.2  # s
    vehicle: KinematicBicycle = field(default_factory=compact_car)
    n_footprint_circles: int = 3
    n_obstacles: int = 4  # box slots of p (the nearest boxes)
    obstacle_margin: float = 0.1  # m, clearance beyond touching
    speed_bounds: tuple[float, float] = (0.0, 1.8)  # v, m/s (forward only; at 2.5 the tracker overshot the bay)
    acceleration_bounds: tuple[float, float] = (-3.0, 1.5)  # a, m/s^2
    steering_bounds: tuple[float, float] = (-0.6, 0.6)  # delta, rad
    acceleration_rate_bounds: tuple[float, float] = (-10.0, 10.0)  # da/dt, m/s^3
    steering_rate_bounds: tuple[float, float] = (-1.5, 1.5)  # ddelta/dt, rad/s
    terminal_speed: float = 0.1  # m/s, |v_H| at most this
    # Task cost ("reach the bay's pose, smoothly"), per step k = 1..H.
    position_weight: float = 1.0  # per m^2 from the goal position
    heading_weight: float = 4.0  # per unit of 1 - cos(psi - psi_goal)
    acceleration_weight: float = 0.05  # per (m/s^2)^2
    steering_weight: float = 0.5  # per rad^2

    def __post_init__(self) -> None:
        self._check_structure()
        self._check_vehicle()
        check_dataclass_fields(
            self, integers={"n_footprint_circles": 1, "n_obstacles": 0},
            nonnegative=("obstacle_margin", "terminal_speed", "position_weight", "heading_weight",
                         "acceleration_weight", "steering_weight"),
            pairs=("speed_bounds", "acceleration_bounds", "steering_bounds", "acceleration_rate_bounds",
                   "steering_rate_bounds"))

    def build_nlp(self) -> TrajectoryNLP:
        controls, v = self.dynamics.control_names, self.dynamics.index("v")
        groups: list[ConstraintGroup] = [
            ControlBounds(controls, (self.acceleration_bounds[0], self.steering_bounds[0]),
                          (self.acceleration_bounds[1], self.steering_bounds[1])),
            ControlRateBounds(controls, (self.acceleration_rate_bounds[0], self.steering_rate_bounds[0]),
                              (self.acceleration_rate_bounds[1], self.steering_rate_bounds[1]), dt=self.dt),
            StateBounds((StateBound("v", v, *self.speed_bounds),)),
            TerminalSpeed(v, self.terminal_speed),
        ]
        if self.n_obstacles:
            groups.append(BoxClearance(self.footprint, self.n_obstacles, self.obstacle_margin))
        return TrajectoryNLP(self.dynamics, self.horizon, self.dt, groups, task_cost=self.task_cost,
                             task_blocks=[ParameterBlock("goal", (3,), "the bay's pose [x m, y m, psi rad]")])

    def task_cost(self, trajectory: Trajectory, params: Mapping[str, Any], ops: ArrayOps):
        """Squared distance to the bay's position and heading misalignment at k = 1..H, plus effort."""
        goal = params["goal"][..., None, :]
        states, controls = trajectory.states[..., 1:, :], trajectory.controls
        dx, dy = states[..., 0:1] - goal[..., 0:1], states[..., 1:2] - goal[..., 1:2]
        misalignment = 1.0 - ops.cos(states[..., 2:3] - goal[..., 2:3])
        a, delta = controls[..., 0:1], controls[..., 1:2]
        per_step = (self.position_weight * (dx * dx + dy * dy) + self.heading_weight * misalignment
                    + self.acceleration_weight * a * a + self.steering_weight * delta * delta)
        return ops.sum(per_step, axis=-2)

    def instance(self, state: Sequence[float], goal: Sequence[float],
                 boxes: np.ndarray | Sequence[Sequence[float]] = (), previous_control: Sequence[float] | None = None,
                 reference_states: np.ndarray | None = None, observation: Observation | None = None) -> ProblemInstance:
        """A planning step (boxes as ``[x, y, half_x, half_y]`` rows in m, the goal pose ``[x, y, psi]``)."""
        state = np.asarray(state, float)
        parameters = self.base_parameters(state, previous_control, reference_states)
        parameters["goal"] = np.asarray(goal, float).reshape(3)
        if self.n_obstacles:
            parameters["boxes"] = padded_boxes(boxes, state, self.n_obstacles)
        return ProblemInstance(self, parameters, observation)

    def render_image(self, instance: ProblemInstance, points: np.ndarray) -> np.ndarray:
        boxes = instance.parameters["boxes"] if self.n_obstacles else np.zeros((0, 4))
        return inside_boxes(points, boxes)[None].astype(np.float32)

    def measurement(self, instance: ProblemInstance) -> np.ndarray:
        params = instance.parameters
        return measurement_of(params["initial_state"], params["goal"])

    @classmethod
    def instance_from_fields(cls, data: Mapping[str, Any]) -> ProblemInstance:
        check_known_fields(data, COMMON_FIELDS | {"goal", "boxes"})
        boxes = read_boxes(data.get("boxes", []), PARKING_LIMITS.obstacles)
        world = cls().structure_from_fields(data, n_obstacles=max(cls.n_obstacles, len(boxes)))
        check_structure(cls.name, world.horizon, len(boxes), obstacle_field="boxes")
        common = world.common_fields(data)
        if data.get("goal") is None:
            raise InstanceError("goal", "is required (the bay's pose [x m, y m, psi rad])")
        return world.instance(common["state"], read_vector(data["goal"], "goal", 3), boxes,
                              common["previous_control"], common["reference_states"], common["observation"])

    def instance_fields(self, instance: ProblemInstance) -> dict[str, Any]:
        fields = self.common_instance_fields(instance)
        fields["goal"] = instance.parameters["goal"].tolist()
        if self.n_obstacles:  # padding included, so the round trip keeps the structure
            fields["boxes"] = instance.parameters["boxes"].tolist()
        return fields


def read_boxes(value: Any, max_rows: int) -> np.ndarray:
    """Boxes ``[x, y, half_x, half_y]`` (m) with half-sizes >= 0, shape ``(n, 4)``."""
    boxes = read_rows(value, "boxes", 4, max_rows=max_rows)
    negative = np.argwhere(boxes[:, 2:] < 0)
    if negative.size:
        i, j = (int(v) for v in negative[0])
        raise InstanceError(f"boxes[{i}][{j + 2}]", f"half-size must be >= 0 m, got {boxes[i, j + 2]}")
    return boxes


def padded_boxes(boxes: Any, state: np.ndarray, n_slots: int) -> np.ndarray:
    """At most ``n_slots`` boxes, padded with far-away boxes of size 0 (their rows stay inactive)."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    if boxes.shape[0] > n_slots:
        raise ValueError(f"got {boxes.shape[0]} boxes, the structure has {n_slots} slots")
    dummy = [state[0] + DUMMY_OBSTACLE_DISTANCE, state[1] + DUMMY_OBSTACLE_DISTANCE, 0.0, 0.0]
    return np.vstack([boxes, np.tile(dummy, (n_slots - boxes.shape[0], 1))])


def inside_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Points ``(..., 2)`` inside any box ``[x, y, half_x, half_y]`` (``(n, 4)``)."""
    mask = np.zeros(points.shape[:-1], dtype=bool)
    for cx, cy, hx, hy in np.asarray(boxes, float).reshape(-1, 4):
        if hx > 0 and hy > 0:
            mask |= (np.abs(points[..., 0] - cx) <= hx) & (np.abs(points[..., 1] - cy) <= hy)
    return mask


def measurement_of(state: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """[v (m/s), the goal's position ahead and to the left (m), its heading relative to the car's (rad)]."""
    forward, left = into_frame(goal[0] - state[0], goal[1] - state[1], state[2])
    heading = float(np.arctan2(np.sin(goal[2] - state[2]), np.cos(goal[2] - state[2])))
    return np.array([state[3], float(forward), float(left), heading])
