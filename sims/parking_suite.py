"""The parking world's suite: pure-pursuit expert episodes in random lots, the vehicle PID
tracker, parking metrics (parked, collision, time, how far from the bay it ended)."""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numpy as np

from .environment import Environment, EpisodeRecord, Outcome
from .geometry import wrap_angle
from .parking import ParkingEnvironment, ParkingEnvironmentConfig, ParkingExpert, boxes_raster, generate_parking_episode
from .raster import RasterSpec
from .simulator import Controller
from .trackers import Tracker, VehiclePidTracker
from .world_suite import DataSpec, SimWorld

DATA_SEED_STRIDE = 100_003  # data set seed s draws its lots from s * stride + episode


class ParkingSim(SimWorld):
    name = "parking"
    default_raster: ClassVar[RasterSpec] = ParkingEnvironmentConfig().raster
    animation_view_m = 30.0
    scene_arrays: ClassVar[Mapping[str, tuple[str, int]]] = {"boxes": ("box_offsets", 4)}

    def check_dataset_spec(self, spec: DataSpec) -> None:
        if any(spec.start_spread):
            raise ValueError("DatasetSpec.start_spread is the driving world's; parking starts are drawn per lot")

    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        return ParkingEnvironment(generate_parking_episode(spec.seed * DATA_SEED_STRIDE + index)), ParkingExpert()

    def episode_scene(self, env: Environment) -> dict[str, np.ndarray]:
        return {"boxes": env.episode.boxes}

    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        return boxes_raster(scene["boxes"], state, spec.raster_spec).astype(np.uint8)

    def expert(self) -> Controller:
        return ParkingExpert()

    def tracker(self) -> Tracker:
        return VehiclePidTracker(self.structure().vehicle)

    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> dict[str, Any]:
        final = record.final_state
        collision = record.outcome is Outcome.COLLISION or any("collision" in s.events for s in record.steps)
        return {"failure": record.outcome.value, "goal_reached": record.outcome is Outcome.GOAL, "collision": collision,
                "final_distance_m": env.goal_distance(final),
                "final_heading_error_rad": abs(float(wrap_angle(final[2] - env.episode.goal[2])))}

    def failed_episode_metrics(self) -> dict[str, Any]:
        return {"goal_reached": False, "final_distance_m": None, "final_heading_error_rad": None}
