"""The robot world's suite: DWA expert episodes among random obstacles, the flatness tracker,
goal-reaching metrics (paper Table I)."""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numpy as np

from .diagnosis import robot_failure
from .dwa import DwaExpert
from .environment import Environment, EpisodeRecord, Outcome
from .metrics import kinematic_violations
from .raster import RasterSpec, occupancy_raster
from .robot import RobotEnvironment, generate_robot_episode
from .simulator import Controller
from .trackers import Tracker, UnicycleFlatnessTracker
from .world_suite import DataSpec, SimWorld


class RobotSim(SimWorld):
    name = "robot"
    default_raster: ClassVar[RasterSpec] = RasterSpec()
    animation_view_m = 30.0
    scene_arrays: ClassVar[Mapping[str, tuple[str, int]]] = {"obstacles": ("obstacle_offsets", 3)}

    def check_dataset_spec(self, spec: DataSpec) -> None:
        if any(spec.start_spread):
            raise ValueError("DatasetSpec.start_spread is the driving world's; the robot's starts are drawn "
                             "by DatasetSpec.robot_episodes")

    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        episode = generate_robot_episode(spec.seed * 100_003 + index, spec.robot_episodes)
        return RobotEnvironment(episode), DwaExpert()

    def episode_scene(self, env: Environment) -> dict[str, np.ndarray]:
        return {"obstacles": env.episode.obstacles}  # every obstacle, not only the NLP's nearest

    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        return occupancy_raster(scene["obstacles"], state, spec.raster_spec).astype(np.uint8)

    def expert(self) -> Controller:
        return DwaExpert()

    def tracker(self) -> Tracker:
        return UnicycleFlatnessTracker()

    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> dict[str, Any]:
        kcv = kinematic_violations(record)
        return {"failure": robot_failure(record, env.episode.goal, env.episode.obstacles, env.world.robot_radius),
                "goal_reached": record.outcome is Outcome.GOAL,
                "collision": record.outcome is Outcome.COLLISION or any("collision" in s.events for s in record.steps),
                "kcv_count": kcv.count, "kcv_checks": kcv.checks, "kcv_percent": kcv.percent}

    def failed_episode_metrics(self) -> dict[str, Any]:
        return {"goal_reached": False, "kcv_count": 0, "kcv_checks": 0, "kcv_percent": 0.0}
