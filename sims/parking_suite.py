"""The parking world's suite: pure-pursuit expert episodes in random lots, the vehicle PID
tracker, parking metrics (parked, collision, time, how far from the bay it ended)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from .environment import Environment, EpisodeRecord, Outcome
from .geometry import wrap_angle
from .parking import (ParkingEnvironment, ParkingEnvironmentConfig, ParkingEpisodeConfig, ParkingExpert, boxes_raster,
                      generate_parking_episode)
from .raster import RasterSpec
from .simulator import Controller
from .trackers import Tracker, VehiclePidTracker
from .world_suite import PLANNER_ERROR, DataSpec, SimWorld

DATA_SEED_STRIDE = 100_003  # data set seed s draws its lots from s * stride + episode


@dataclass(frozen=True)
class ParkingRowMetrics:
    """The parking world's entries of an episode's result row."""

    failure: str  # the outcome, or "planner_error"
    goal_reached: bool  # parked: in the bay, aligned, at rest
    collision: bool
    final_distance_m: float | None  # from the car's centre to the bay's at the end (None: never ran)
    final_heading_error_rad: float | None


class ParkingSim(SimWorld):
    name = "parking"
    default_raster: ClassVar[RasterSpec] = ParkingEnvironmentConfig().raster
    animation_view_m = 30.0
    scene_arrays: ClassVar[Mapping[str, tuple[str, int]]] = {"boxes": ("box_offsets", 4)}
    metrics_type: ClassVar[type] = ParkingRowMetrics
    gym_id = "Parking"
    episode_config_type: ClassVar[type] = ParkingEpisodeConfig

    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        episode = generate_parking_episode(spec.seed * DATA_SEED_STRIDE + index, spec.episode_config)
        return ParkingEnvironment(episode), ParkingExpert()

    def episode_scene(self, env: Environment) -> dict[str, np.ndarray]:
        return {"boxes": env.episode.boxes}

    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        return boxes_raster(scene["boxes"], state, spec.raster_spec).astype(np.uint8)

    def expert(self) -> Controller:
        return ParkingExpert()

    def tracker(self) -> Tracker:
        return VehiclePidTracker(self.structure().vehicle)

    def gym_environment(self, seed: int) -> Environment:
        return ParkingEnvironment(generate_parking_episode(seed))

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        world = self.structure()
        return (np.array([world.acceleration_bounds[0], world.steering_bounds[0]]),
                np.array([world.acceleration_bounds[1], world.steering_bounds[1]]))

    def measurement_bounds(self, **options: Any) -> tuple[np.ndarray, np.ndarray]:
        reach = 100.0  # m, beyond any lot's extent
        speed = self.structure().speed_bounds
        return np.array([speed[0], -reach, -reach, -np.pi]), np.array([speed[1], reach, reach, np.pi])

    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> ParkingRowMetrics:
        final = record.final_state
        return ParkingRowMetrics(
            failure=record.outcome.value, goal_reached=record.outcome is Outcome.GOAL,
            collision=record.outcome is Outcome.COLLISION or any("collision" in s.events for s in record.steps),
            final_distance_m=env.goal_distance(final),
            final_heading_error_rad=abs(float(wrap_angle(final[2] - env.episode.goal[2]))))

    def failed_episode_metrics(self) -> ParkingRowMetrics:
        return ParkingRowMetrics(PLANNER_ERROR, goal_reached=False, collision=False, final_distance_m=None,
                                 final_heading_error_rad=None)
