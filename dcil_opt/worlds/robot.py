"""Mobile-robot world (paper MRE, docs/design.md §3): unicycle among circular obstacles."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..constraints import ControlBounds, ControlRateBounds, ObstacleClearance, Trajectory
from ..dynamics import Unicycle
from ..geometry import Footprint, into_frame
from ..limits import ROBOT_LIMITS, check_structure
from ..ops import ArrayOps
from ..parameters import ParameterBlock
from ..rendering import inside_discs
from ..transcription import TrajectoryNLP
from ..types import Observation, ProblemInstance
from ..validation import InstanceError, check_dataclass_fields, check_known_fields, read_obstacles, read_vector
from .base import COMMON_FIELDS, World, padded_obstacles

@dataclass(frozen=True)
class RobotWorld(World):
    """Structure of the robot NLP; defaults are the paper's numbers."""

    name: ClassVar[str] = "robot"
    measurement_names: ClassVar[tuple[str, ...]] = ("v", "omega", "d_goal", "theta_goal")
    image_channels: ClassVar[int] = 1  # binary occupancy
    image_value_range: ClassVar[tuple[float, float]] = (0.0, 1.0)

    horizon: int = 10
    dt: float = 0.3  # s
    robot_radius: float = 1.0  # m
    obstacle_margin: float = 0.1  # m, extra clearance beyond the touching distance
    n_obstacles: int = 3
    speed_bounds: tuple[float, float] = (-0.5, 1.0)  # v, m/s
    yaw_rate_bounds: tuple[float, float] = (-0.7, 0.7)  # omega, rad/s
    acceleration_bounds: tuple[float, float] = (-0.2, 0.2)  # dv/dt, m/s^2
    yaw_acceleration_bounds: tuple[float, float] = (-0.7, 0.7)  # domega/dt, rad/s^2
    goal_weight: float = 1.0  # task cost per m^2 of distance to the goal, per step
    yaw_rate_weight: float = 0.1  # task cost per (rad/s)^2 of omega, per step

    def __post_init__(self) -> None:
        self._check_structure()
        check_dataclass_fields(self, integers={"n_obstacles": 0},
                               nonnegative=("robot_radius", "obstacle_margin", "goal_weight", "yaw_rate_weight"),
                               pairs=("speed_bounds", "yaw_rate_bounds", "acceleration_bounds",
                                      "yaw_acceleration_bounds"))

    @property
    def dynamics(self) -> Unicycle:
        return Unicycle()

    @property
    def footprint(self) -> Footprint:
        return Footprint.single_circle(self.robot_radius)

    def build_nlp(self) -> TrajectoryNLP:
        controls = self.dynamics.control_names
        groups = [
            ControlBounds(
                controls,
                (self.speed_bounds[0], self.yaw_rate_bounds[0]),
                (self.speed_bounds[1], self.yaw_rate_bounds[1]),
            ),
            ControlRateBounds(
                controls,
                (self.acceleration_bounds[0], self.yaw_acceleration_bounds[0]),
                (self.acceleration_bounds[1], self.yaw_acceleration_bounds[1]),
                dt=self.dt,
            ),
        ]
        if self.n_obstacles:
            groups.append(ObstacleClearance(self.footprint, self.n_obstacles, self.obstacle_margin))
        return TrajectoryNLP(
            self.dynamics,
            self.horizon,
            self.dt,
            groups,
            task_cost=self.task_cost,
            task_blocks=[ParameterBlock("goal", (2,), "goal position [x m, y m]")],
        )

    def task_cost(self, trajectory: Trajectory, params: Mapping[str, Any], ops: ArrayOps):
        """Reach the goal: squared distance to it at k = 1..H plus a small turning penalty."""
        goal = params["goal"][..., None, :]
        dx = trajectory.states[..., 1:, 0:1] - goal[..., 0:1]
        dy = trajectory.states[..., 1:, 1:2] - goal[..., 1:2]
        omega = trajectory.controls[..., 1:2]
        reach = ops.sum(self.goal_weight * (dx * dx + dy * dy), axis=-2)
        turning = ops.sum(self.yaw_rate_weight * omega * omega, axis=-2)
        return reach + turning

    def instance(
        self,
        state: Sequence[float],
        goal: Sequence[float],
        obstacles: np.ndarray | Sequence[Sequence[float]] = (),
        previous_control: Sequence[float] | None = None,
        reference_states: np.ndarray | None = None,
        observation: Observation | None = None,
    ) -> ProblemInstance:
        """A planning step of this structure (obstacles as ``[x, y, radius]`` rows, in m)."""
        state = np.asarray(state, float)
        parameters = self.base_parameters(state, previous_control, reference_states)
        parameters["goal"] = np.asarray(goal, float)
        if self.n_obstacles:
            parameters["obstacles"] = padded_obstacles(obstacles, state, self.n_obstacles)
        return ProblemInstance(self, parameters, observation)

    def render_image(self, instance: ProblemInstance, points: np.ndarray) -> np.ndarray:
        """Occupancy (1, S, S) float32: 1 where a pixel centre lies inside one of the instance's
        obstacles (padding dummies have radius 0 and paint nothing)."""
        obstacles = instance.parameters["obstacles"] if self.n_obstacles else np.zeros((0, 3))
        return inside_discs(points, obstacles)[None].astype(np.float32)

    def measurement(self, instance: ProblemInstance) -> np.ndarray:
        params = instance.parameters
        return measurement_of(params["initial_state"], params["previous_control"], params["goal"])

    @classmethod
    def instance_from_fields(cls, data: Mapping[str, Any]) -> ProblemInstance:
        check_known_fields(data, COMMON_FIELDS | {"obstacles", "goal"})
        obstacles = read_obstacles(data, max_rows=ROBOT_LIMITS.obstacles)
        world = cls().structure_from_fields(data, n_obstacles=max(cls.n_obstacles, len(obstacles)))
        check_structure(cls.name, world.horizon, len(obstacles))
        common = world.common_fields(data)
        if data.get("goal") is not None:
            goal = read_vector(data["goal"], "goal", 2)
        elif common["reference_states"] is not None:
            goal = common["reference_states"][-1, :2]  # unused: a reference selects the objective d
        else:
            raise InstanceError("goal", "is required when no reference is given")
        return world.instance(
            common["state"],
            goal,
            obstacles,
            common["previous_control"],
            common["reference_states"],
            common["observation"],
        )

    def instance_fields(self, instance: ProblemInstance) -> dict[str, Any]:
        fields = self.common_instance_fields(instance)
        fields["goal"] = instance.parameters["goal"].tolist()
        if self.n_obstacles:  # padded dummies included, so the round trip keeps the structure
            fields["obstacles"] = instance.parameters["obstacles"].tolist()
        return fields


def measurement_of(state: np.ndarray, control: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The paper's MRE measurement [v (m/s), omega (rad/s), d_goal (m), theta_goal (rad, robot frame)]
    of a robot at ``state`` that applied ``control``."""
    dx, dy = goal[0] - state[0], goal[1] - state[1]
    forward, left = into_frame(dx, dy, state[2])
    return np.array([control[0], control[1], float(np.hypot(forward, left)), float(np.arctan2(left, forward))])
