"""Driving world (paper SDE, docs/design.md §3): kinematic bicycle in a lane corridor with stop lines."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..constraints import (
    ControlBounds,
    LaneCorridor,
    ObstacleClearance,
    StateBound,
    StateBounds,
    StopLine,
    Trajectory,
    control_rates,
)
from ..dynamics import KinematicBicycle
from ..geometry import (SEGMENT_FIELDS, SEGMENT_LENGTH_EPS, closest_segments, into_frame, polyline_segments, segment_window,
                        signed_distance_to_candidates,
                        signed_distance_to_line, signed_distance_to_polyline)
from ..limits import DRIVING_LIMITS, check_structure
from ..ops import NUMPY, ArrayOps
from ..parameters import ParameterBlock
from ..rendering import corridor_bev
from ..transcription import TrajectoryNLP
from ..types import Observation, Plan, ProblemInstance, SolveStatus
from ..validation import (
    InstanceError,
    check_dataclass_fields,
    check_known_fields,
    read_number,
    read_obstacles,
    read_polyline,
    read_rows,
)
from .base import COMMON_FIELDS, SegmentCandidates, World, padded_obstacles
from .car import CarBody

DRIVING_FIELDS = {"lane_left", "lane_right", "stop_line", "v_max", "obstacles"}
# Parameter features (DrivingWorld.parameter_features): lengths are divided by this, and a stop line
# farther than STOP_LINE_REACH_M ahead (the inactive far line included) reads as that far.
FEATURE_LENGTH_SCALE_M = 10.0
STOP_LINE_REACH_M = 60.0


@dataclass(frozen=True)
class DrivingWorld(CarBody, World):
    """Structure of the driving NLP; defaults are the paper's numbers (Lincoln MKZ, H = 20)."""

    name: ClassVar[str] = "driving"
    measurement_names: ClassVar[tuple[str, ...]] = ("v_x", "v_y", "a_x", "a_y", "v_limit")
    image_channels: ClassVar[int] = 3  # RGB bird's-eye view
    image_value_range: ClassVar[tuple[float, float]] = (0.0, 255.0)

    horizon: int = 20
    dt: float = 0.2  # s
    vehicle: KinematicBicycle = field(default_factory=KinematicBicycle)
    n_footprint_circles: int = 4
    n_segments: int = 10  # per lane boundary polyline
    n_obstacles: int = 0  # other road users as circles; none in the paper's "Empty" scenario
    obstacle_margin: float = 0.1  # m
    acceleration_bounds: tuple[float, float] = (-8.0, 4.0)  # a, m/s^2
    steering_bounds: tuple[float, float] = (-1.0, 1.0)  # delta, rad
    speed_limit: float = 8.33  # default v_max, m/s
    far_stop_line_distance: float = 1.0e3  # m ahead, when no light demands a stop
    # Task cost weights ("follow the lane centre at the speed limit, comfortably").
    lateral_weight: float = 1.0  # per m^2 of offset from the lane centre, per step
    speed_weight: float = 0.5  # per (m/s)^2 below/above v_max, per step
    acceleration_weight: float = 0.05  # per (m/s^2)^2
    steering_weight: float = 0.5  # per rad^2
    jerk_weight: float = 0.01  # per (m/s^3)^2
    steering_rate_weight: float = 0.5  # per (rad/s)^2
    collision_alpha: float = 1.0  # paper: alpha_c
    stop_line_alpha: float = 2.0  # paper: alpha_s
    kinematic_alpha: float = 1.0  # paper: alpha_k

    def __post_init__(self) -> None:
        self._check_structure()
        self._check_vehicle()
        check_dataclass_fields(
            self, integers={"n_footprint_circles": 1, "n_segments": 1, "n_obstacles": 0},
            positive=("speed_limit", "far_stop_line_distance"),
            nonnegative=("obstacle_margin", "lateral_weight", "speed_weight", "acceleration_weight", "steering_weight",
                         "jerk_weight", "steering_rate_weight", "collision_alpha", "stop_line_alpha", "kinematic_alpha"),
            pairs=("acceleration_bounds", "steering_bounds"))

    def build_nlp(self) -> TrajectoryNLP:
        return self._transcribe(candidates=0)

    def candidate_nlp(self, candidates: int) -> TrajectoryNLP:
        """The NLP whose closest-segment searches (lane corridor, lane-centre cost) look at
        ``candidates`` segments per point and boundary, given in p; 0 is :meth:`nlp`."""
        return _cached_candidate_nlp(self, candidates) if candidates else self.nlp()

    def segment_candidates(self, parameters: Mapping[str, np.ndarray], states: np.ndarray,
                           candidates: int) -> SegmentCandidates:
        """The candidate blocks of :meth:`candidate_nlp`: for each point of planned ``states``
        ``(H + 1, n_x)``, the ``candidates`` consecutive segments around its closest one there."""
        windows = {}
        for block, (px, py) in self._searched_points(states).items():
            windows[block] = [segment_window(parameters[side], px, py, candidates) for side in ("lane_left", "lane_right")]
        blocks = {block: np.stack([rows for rows, _ in sides]) for block, sides in windows.items()}
        first = np.concatenate([first.ravel() for sides in windows.values() for _, first in sides])
        return SegmentCandidates(blocks, first, candidates)

    def candidate_guess(self, instance: ProblemInstance) -> Plan:
        """Where a plan from rest or at speed will go, to choose candidates on (and start from)
        without a warm start: along the left boundary at the start's lateral offset, accelerating
        at the largest acceleration up to the speed limit (the plan cannot go faster), steering
        none. Not dynamically consistent: a starting point for the solver, not a plan."""
        state, left = instance.initial_state, np.asarray(instance.parameters["lane_left"], float)
        time_s = self.dt * np.arange(self.horizon + 1)
        speed = np.minimum(float(instance.parameters["v_max"][0]), state[3] + self.acceleration_bounds[1] * time_s)
        travelled = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * self.dt)])
        segments = polyline_segments(left)
        ax, ay, dx, dy = (segments[:, i] for i in range(4))
        length = np.maximum(np.hypot(dx, dy), np.sqrt(SEGMENT_LENGTH_EPS))  # the Python API takes repeated points
        start_arc = np.concatenate([[0.0], np.cumsum(length)[:-1]])
        first = int(closest_segments(state[0:1], state[1:2], left)[0])
        along = ((state[0] - ax[first]) * dx[first] + (state[1] - ay[first]) * dy[first]) / length[first] ** 2
        arc = start_arc[first] + along * length[first] + travelled
        index = np.clip(np.searchsorted(start_arc, arc, side="right") - 1, 0, len(length) - 1)
        fraction = (arc - start_arc[index]) / length[index]  # beyond the end: straight on
        normal_x, normal_y = -dy[index] / length[index], dx[index] / length[index]
        offset = float(signed_distance_to_polyline(state[0:1], state[1:2], left, NUMPY)[0])
        guess = np.zeros((self.horizon + 1, self.dynamics.n_x))
        guess[:, 0] = ax[index] + fraction * dx[index] + offset * normal_x
        guess[:, 1] = ay[index] + fraction * dy[index] + offset * normal_y
        turn = np.arctan2(dy[index], dx[index]) - state[2]
        guess[:, 2] = state[2] + np.arctan2(np.sin(turn), np.cos(turn))  # the start's own heading branch
        guess[:, 3] = speed
        controls = np.zeros((self.horizon, self.dynamics.n_u))
        controls[:, 0] = np.diff(speed) / self.dt
        return Plan(guess, controls, SolveStatus.SOLVED)

    def closest_segment_indices(self, parameters: Mapping[str, np.ndarray], states: np.ndarray) -> np.ndarray:
        """Each searched point's closest segment at ``states``, in the order of
        :attr:`SegmentCandidates.first`."""
        return np.concatenate([closest_segments(px, py, parameters[side]).ravel()
                               for px, py in self._searched_points(states).values()
                               for side in ("lane_left", "lane_right")])

    def _searched_points(self, states: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The points whose closest boundary segment the NLP searches, by candidate block: the
        footprint circles of k = 1..H (corridor), the states of k = 1..H (lane-centre cost)."""
        future = np.asarray(states, float)[1:]
        cx, cy = self.footprint.centres(future[:, 0:1], future[:, 1:2], future[:, 2:3], NUMPY)
        return {"lane_corridor_candidates": (cx.ravel(), cy.ravel()), "lane_centre_candidates": (future[:, 0], future[:, 1])}

    def _transcribe(self, candidates: int) -> TrajectoryNLP:
        footprint = self.footprint
        groups = [
            ControlBounds(
                self.dynamics.control_names,
                (self.acceleration_bounds[0], self.steering_bounds[0]),
                (self.acceleration_bounds[1], self.steering_bounds[1]),
                alpha=self.kinematic_alpha,
            ),
            StateBounds(
                (StateBound("v", self.dynamics.index("v"), 0.0, "v_max"),),
                alpha=self.kinematic_alpha,
            ),
            LaneCorridor(footprint, self.n_segments, alpha=self.collision_alpha, candidates=candidates,
                         horizon=self.horizon if candidates else 0),
            StopLine(
                footprint,
                speed_index=self.dynamics.index("v"),
                braking_deceleration=-self.acceleration_bounds[0],
                alpha=self.stop_line_alpha,
            ),
        ]
        if self.n_obstacles:
            groups.append(
                ObstacleClearance(footprint, self.n_obstacles, self.obstacle_margin, alpha=self.collision_alpha)
            )
        centre_blocks = (ParameterBlock("lane_centre_candidates", (2, self.horizon, candidates, len(SEGMENT_FIELDS)),
                                        "per boundary (left, right) and state k = 1..H, its candidate segments"),)
        return TrajectoryNLP(self.dynamics, self.horizon, self.dt, groups, task_cost=self.task_cost,
                             task_blocks=centre_blocks if candidates else ())

    def task_cost(self, trajectory: Trajectory, params: Mapping[str, Any], ops: ArrayOps):
        """Lane-centre offset and speed error at k = 1..H; acceleration, steering and their rates."""
        x, y = trajectory.states[..., 1:, 0], trajectory.states[..., 1:, 1]
        if "lane_centre_candidates" in params:  # the candidate NLP (see candidate_nlp)
            distance = signed_distance_to_candidates(x[..., None, :], y[..., None, :], params["lane_centre_candidates"], ops)
            inside_left, inside_right = -distance[..., 0, :], distance[..., 1, :]
        else:
            inside_left = -signed_distance_to_polyline(x, y, params["lane_left"], ops)
            inside_right = signed_distance_to_polyline(x, y, params["lane_right"], ops)
        lateral = 0.5 * (inside_left - inside_right)
        speed_error = trajectory.states[..., 1:, 3] - params["v_max"]
        controls = trajectory.controls
        rates = control_rates(trajectory, params["previous_control"], self.dt, ops)
        per_state = self.lateral_weight * lateral * lateral + self.speed_weight * speed_error * speed_error
        per_control = (
            self.acceleration_weight * controls[..., 0] * controls[..., 0]
            + self.steering_weight * controls[..., 1] * controls[..., 1]
            + self.jerk_weight * rates[..., 0] * rates[..., 0]
            + self.steering_rate_weight * rates[..., 1] * rates[..., 1]
        )
        return ops.sum(per_state, axis=-1, keepdims=True) + ops.sum(per_control, axis=-1, keepdims=True)

    def fitted_polyline(self, points: np.ndarray) -> np.ndarray:
        """A boundary of at most ``n_segments`` segments padded to exactly ``n_segments`` by
        extending its last segment straight on (the corridor continues straight past its end)."""
        points = np.asarray(points, float).reshape(-1, 2)
        missing = self.n_segments + 1 - points.shape[0]
        if points.shape[0] < 2 or missing < 0:
            raise ValueError(
                f"a boundary needs 2..{self.n_segments + 1} points for this structure, got {points.shape[0]}"
            )
        step = points[-1] - points[-2]
        extension = points[-1] + step * np.arange(1, missing + 1)[:, None]
        return np.vstack([points, extension])

    def far_stop_line(self, state: np.ndarray) -> np.ndarray:
        """An inactive stop line ``far_stop_line_distance`` ahead, oriented per :class:`StopLine`."""
        heading = np.array([np.cos(state[2]), np.sin(state[2])])
        left = np.array([-heading[1], heading[0]])
        centre = state[:2] + self.far_stop_line_distance * heading
        return np.array([centre - 10.0 * left, centre + 10.0 * left])

    def instance(
        self,
        state: Sequence[float],
        lane_left: np.ndarray,
        lane_right: np.ndarray,
        stop_line: np.ndarray | None = None,
        v_max: float | None = None,
        obstacles: np.ndarray | Sequence[Sequence[float]] = (),
        previous_control: Sequence[float] | None = None,
        reference_states: np.ndarray | None = None,
        observation: Observation | None = None,
    ) -> ProblemInstance:
        """A planning step of this structure; lengths in m, v_max in m/s."""
        state = np.asarray(state, float)
        parameters = self.base_parameters(state, previous_control, reference_states)
        parameters["lane_left"] = self.fitted_polyline(lane_left)
        parameters["lane_right"] = self.fitted_polyline(lane_right)
        parameters["stop_line"] = (
            self.far_stop_line(state) if stop_line is None else np.asarray(stop_line, float)
        )
        parameters["v_max"] = np.array([self.speed_limit if v_max is None else v_max])
        if self.n_obstacles:
            parameters["obstacles"] = padded_obstacles(obstacles, state, self.n_obstacles)
        return ProblemInstance(self, parameters, observation)

    @classmethod
    def instance_from_fields(cls, data: Mapping[str, Any]) -> ProblemInstance:
        check_known_fields(data, COMMON_FIELDS | DRIVING_FIELDS)
        for name in ("lane_left", "lane_right"):
            if name not in data:
                raise InstanceError(name, "is required (a polyline of [x, y] points in m)")
        lane_left = read_polyline(data["lane_left"], "lane_left", DRIVING_LIMITS.boundary_points)
        lane_right = read_polyline(data["lane_right"], "lane_right", DRIVING_LIMITS.boundary_points)
        stop_line = None
        if data.get("stop_line") is not None:
            stop_line = read_rows(data["stop_line"], "stop_line", 2)
            if stop_line.shape[0] != 2:
                raise InstanceError("stop_line", f"must be two points [[x1, y1], [x2, y2]], got {stop_line.shape[0]}")
            if np.hypot(*(stop_line[1] - stop_line[0])) < 1e-6:
                raise InstanceError("stop_line", "its two points coincide")
        obstacles = read_obstacles(data, max_rows=DRIVING_LIMITS.obstacles)
        v_max = read_number(data, "v_max", cls.speed_limit, positive=True)
        n_segments = max(cls.n_segments, len(lane_left) - 1, len(lane_right) - 1)
        world = cls().structure_from_fields(data, n_segments=n_segments, n_obstacles=len(obstacles))
        longer = "lane_left" if len(lane_left) >= len(lane_right) else "lane_right"
        check_structure(cls.name, world.horizon, len(obstacles), n_segments, longer)
        common = world.common_fields(data)
        return world.instance(
            common["state"],
            lane_left,
            lane_right,
            stop_line,
            v_max,
            obstacles,
            common["previous_control"],
            common["reference_states"],
            common["observation"],
        )

    def parameter_feature_names(self) -> tuple[str, ...]:
        points = range(self.n_segments + 1)
        return (*(f"lane_centre[{i}].x" for i in points), *(f"lane_centre[{i}].y" for i in points), "stop_line_distance")

    def parameter_features(self, params, ops):
        """The lane centre (midpoints of the boundaries' vertices) in the frame of x_init, and the
        distance ahead to the stop line p holds (the far, inactive one when no light demands a stop),
        clipped to [0, STOP_LINE_REACH_M]; lengths over FEATURE_LENGTH_SCALE_M."""
        state = params["initial_state"]
        x0, y0, heading = state[..., 0:1], state[..., 1:2], state[..., 2:3]
        centre = 0.5 * (params["lane_left"] + params["lane_right"])
        dx, dy = centre[..., 0] - x0, centre[..., 1] - y0
        forward, left = into_frame(dx, dy, heading, ops)
        stop = ops.clip(signed_distance_to_line(x0, y0, params["stop_line"], ops), 0.0, STOP_LINE_REACH_M)
        return ops.concatenate([forward, left, stop], axis=-1) / FEATURE_LENGTH_SCALE_M

    def render_image(self, instance: ProblemInstance, points: np.ndarray) -> np.ndarray:
        """RGB BEV (3, S, S) uint8 of the corridor the instance describes: its lane, the lane marking
        on the left boundary, the oncoming lane beyond it, the stop line and the ego. A town's other
        roads and the light colours are not in an instance; the simulator's BEV draws them."""
        params = instance.parameters
        return corridor_bev(points, params["initial_state"], params["lane_left"], params["lane_right"],
                            params["stop_line"], (self.vehicle.length, self.vehicle.width))

    def measurement(self, instance: ProblemInstance) -> np.ndarray:
        params = instance.parameters
        return self.measurement_of(params["initial_state"], params["previous_control"], float(params["v_max"][0]))

    def measurement_of(self, state: np.ndarray, control: np.ndarray, v_limit: float) -> np.ndarray:
        """The paper's SDE measurement: body-frame velocity [v_x, v_y] (m/s, from the slip angle of the
        previous steering), acceleration [a_x, a_y] (m/s^2: the previous longitudinal command and the
        centripetal v * yaw rate) and the speed limit (m/s)."""
        vehicle = self.vehicle
        ratio = vehicle.rear_axle_to_centre / (vehicle.front_axle_to_centre + vehicle.rear_axle_to_centre)
        beta = np.arctan(ratio * np.tan(control[1]))
        v = state[3]
        yaw_rate = v / vehicle.rear_axle_to_centre * np.sin(beta)
        return np.array([v * np.cos(beta), v * np.sin(beta), control[0], v * yaw_rate, v_limit])

    def instance_fields(self, instance: ProblemInstance) -> dict[str, Any]:
        params = instance.parameters
        fields = self.common_instance_fields(instance)
        fields.update(
            lane_left=params["lane_left"].tolist(),
            lane_right=params["lane_right"].tolist(),
            stop_line=params["stop_line"].tolist(),
            v_max=float(params["v_max"][0]),
        )
        if self.n_obstacles:
            fields["obstacles"] = params["obstacles"].tolist()
        return fields


@lru_cache(maxsize=16)
def _cached_candidate_nlp(world: DrivingWorld, candidates: int) -> TrajectoryNLP:
    return world._transcribe(candidates)
