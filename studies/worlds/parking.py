"""The parking world in the studies: profile sizes, unseen lots, starts inside a box's margin."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, Mapping

import numpy as np

from dcil_opt import NUMPY
from dcil_opt.losses import SoftLossConfig
from dcil_opt.networks import NetworkShape
from dcil_opt.worlds.parking import box_signed_distance
from reports import MeanStd, Path2D, Table, method_label
from sims.environment import Environment
from sims.parking import ParkingEnvironment, ParkingEpisode, ParkingEpisodeConfig, generate_parking_episode
from sims.raster import RasterSpec

from .base import MarginStartWorld, ProfileSizes, StartCounts

PROBE_BOX_HALF_M = 0.5  # the box added beside the car for a start inside its margin


class ParkingStudy(MarginStartWorld):
    name = "parking"
    default_study: ClassVar[bool] = False  # a study runs it when --worlds names it
    loss: ClassVar[SoftLossConfig] = SoftLossConfig(lambda_g=0.5, lambda_h=0.5)
    correction_step = 1e-3
    # Not yet sized on measurements: an episode is ~85 steps, so "default" holds ~6k samples.
    # There is no paper counterpart; "paper" is the largest.
    sizes: ClassVar[dict[str, ProfileSizes]] = {"smoke": ProfileSizes(4, 3, 48, 3),
                                                "default": ProfileSizes(200, 3, 64, 15),
                                                "paper": ProfileSizes(600, 1, 128, 50)}
    metrics = ("goal_reached", "collision", "duration_s", "final_distance_m", "planner_error")
    value_ranges = {"duration_s": (0.0, math.inf), "final_distance_m": (0.0, math.inf)}
    rate, score = "goal_reached", "duration_s"
    key_metrics = (("parked [%]", "goal_reached"), ("CR [%]", "collision"), ("final distance [m]", "final_distance_m"),
                   ("time [s]", "duration_s"))
    task_column = ("parked [%]", "goal_reached", 100.0)
    robustness_caption = "the car spawned inside a box's safety margin (grey: boxes)"
    view_margin_m = 3.0
    headline = ("parking: parked rate", "goal_reached", 100.0)
    budget_quality = (("parked [%]", "goal_reached", 100.0, True), ("CR [%]", "collision", 100.0, False))
    summary_columns = (("parked", "goal_reached", 100.0), ("CR", "collision", 100.0), ("time", "duration_s", 1.0),
                       ("dist", "final_distance_m", 1.0))

    # Closed loop: about three times the expert's time (8-10 s), so a stuck car ends by timeout.
    closed_loop_counts = {"smoke": StartCounts(1, 2.0), "default": StartCounts(30, 30.0), "paper": StartCounts(76, 30.0)}
    infeasible_counts = {"smoke": StartCounts(1, 1.5, (0.05,)), "default": StartCounts(6, 15.0, (0.03, 0.06, 0.09)),
                         "paper": StartCounts(76, 15.0, (0.03, 0.06, 0.09))}

    def raster(self, size_px: int) -> RasterSpec:
        return RasterSpec(size_px=size_px, px_per_m=size_px / 16.0)  # 16 m around the car

    def network(self, profile: str) -> dict[str, Any]:
        return dict(network=NetworkShape(encoder="lenet"), measurement_inputs=None)

    def test_episode(self, seed: int, time_limit_s: float | None) -> ParkingEpisode:
        return generate_parking_episode(seed, ParkingEpisodeConfig(time_limit_s=time_limit_s or ParkingEpisodeConfig().time_limit_s))

    def with_margin(self, episode: ParkingEpisode, depth_m: float) -> ParkingEpisode:
        return _with_margin_box(episode, depth_m)

    def environment_of(self, episode: ParkingEpisode) -> Environment:
        return ParkingEnvironment(episode)

    def panel_scene(self, env: Environment) -> dict[str, Any]:
        paths = [Path2D(_rectangle(box), "boxes" if i == 0 else "_boxes", None, "-", 0.8)
                 for i, box in enumerate(env.episode.boxes)]
        return {"paths": paths}

    def closed_loop_table(self, section: Mapping[str, Any]) -> Table:
        rows = tuple((method_label(method), MeanStd.of(entry["metrics"]["goal_reached"], 100.0),
                      MeanStd.of(entry["metrics"]["collision"], 100.0), MeanStd.of(entry["metrics"]["duration_s"]),
                      MeanStd.of(entry["metrics"]["final_distance_m"]))
                     for method, entry in section["methods"].items())
        return Table("table_parking", "Closed loop, parking world: parked ↑, collisions ↓, time ↓ and the final "
                     "distance to the bay's centre ↓. Mean ± std over episodes and seeds.",
                     ("method", "parked [%]", "CR [%]", "time [s]", "final distance [m]"), rows)


def _rectangle(box: np.ndarray) -> np.ndarray:
    x, y, hx, hy = box
    return np.array([[x - hx, y - hy], [x + hx, y - hy], [x + hx, y + hy], [x - hx, y + hy], [x - hx, y - hy]])


def _with_margin_box(episode: ParkingEpisode, depth: float) -> ParkingEpisode:
    """The episode with a box to the left of the car at its start, its nearest footprint circle
    ``depth`` m inside the box's safety distance (radius + margin) but not touching it."""
    world = episode.world
    if not 0 < depth < world.obstacle_margin:
        raise ValueError(f"Scenario.start.margin_depth_m must be in (0, {world.obstacle_margin}) m, got {depth}")
    footprint, heading = world.footprint, episode.start[2]
    centres = footprint.centre_points([*episode.start, 0.0])
    left = np.array([-np.sin(heading), np.cos(heading)])

    def shortfall(distance: float) -> float:  # how deep the circles reach into the margin
        box = np.array([*(episode.start[:2] + distance * left), PROBE_BOX_HALF_M, PROBE_BOX_HALF_M])
        gap = np.min(box_signed_distance(centres[:, 0], centres[:, 1], box, NUMPY))
        return footprint.radius + world.obstacle_margin - float(gap)

    near, far = 0.0, 10.0  # shortfall falls as the box moves away: bisect for the wanted depth
    for _ in range(60):
        middle = 0.5 * (near + far)
        near, far = (middle, far) if shortfall(middle) > depth else (near, middle)
    box = [*(episode.start[:2] + far * left), PROBE_BOX_HALF_M, PROBE_BOX_HALF_M]
    return dataclasses.replace(episode, boxes=np.vstack([episode.boxes, box]))
