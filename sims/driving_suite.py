"""The driving world's suite: rule-based driver routes through the training towns, the PID
tracker, CARLA-style route metrics (paper Table II)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any, ClassVar, Mapping

import numpy as np

from .diagnosis import driving_failure
from .driver import DRIVER_REVISION, NOISY_DRIVER, DriverConfig, RuleBasedDriver
from .driving import STOP_LINE_REVISION, DrivingEnvironment, DrivingEpisode
from .environment import Environment, EpisodeRecord
from .metrics import driving_episode_metrics
from .raster import DRIVING_RASTER, RasterSpec, TownFrame, bev_raster
from .simulator import Controller
from .town import TOWN_FAMILIES, Route
from .trackers import Tracker, VehiclePidTracker
from .world_suite import PLANNER_ERROR, DataSpec, SimWorld


@dataclass(frozen=True)
class DrivingRowMetrics:
    """The driving world's entries of an episode's result row (paper Table II; sims.metrics)."""

    failure: str  # sims.diagnosis' circumstance, or "planner_error"
    success: bool
    driving_score: float  # %
    route_completion_percent: float
    infraction_penalty_percent: float
    distance_km: float
    outside_lane_m: float
    wrong_lane_m: float
    collision: bool
    # How often each infraction began (CARLA's list; blocked and route deviation end the route).
    collision_layout_count: int = 0
    red_light_count: int = 0
    outside_lane_count: int = 0
    wrong_lane_count: int = 0
    blocked_count: int = 0
    route_deviation_count: int = 0


@dataclass(frozen=True)
class DrivingDataEpisodes:
    """A driving data set's routes (DatasetSpec.episode_config): ``route_length_m`` long, through
    ``n_towns`` towns of ``town_family`` in turn, demonstrated by ``driver`` (its noise included)."""

    town_family: str = "train"
    n_towns: int = 2
    route_length_m: float = 200.0
    driver: DriverConfig = NOISY_DRIVER
    # Each route's car is spawned off its lane centre by a seeded uniform draw within
    # ±start_spread[0] m sideways and ±start_spread[1] rad in heading (its expert drives it back),
    # so that the data holds slow, off-centre states; the driver's noise barely moves a slow car.
    start_spread: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_spread", tuple(self.start_spread))  # JSON gives lists
        if self.town_family not in TOWN_FAMILIES:
            raise ValueError(f"DrivingDataEpisodes.town_family must be one of {sorted(TOWN_FAMILIES)}, "
                             f"got {self.town_family!r}")
        if isinstance(self.n_towns, bool) or not isinstance(self.n_towns, int) or self.n_towns < 1:
            raise ValueError(f"DrivingDataEpisodes.n_towns must be an integer >= 1, got {self.n_towns!r}")
        if not (np.isfinite(self.route_length_m) and self.route_length_m > 0):
            raise ValueError(f"DrivingDataEpisodes.route_length_m must be > 0 m, got {self.route_length_m!r}")
        spread = self.start_spread
        if len(spread) != 2 or not all(np.isfinite(v) and v >= 0 for v in spread):
            raise ValueError(f"DrivingDataEpisodes.start_spread must be two finite values >= 0 (m, rad), got {spread!r}")


class DrivingSim(SimWorld):
    name = "driving"
    default_raster: ClassVar[RasterSpec] = DRIVING_RASTER
    animation_view_m = 50.0
    metrics_type: ClassVar[type] = DrivingRowMetrics
    gym_id = "Driving"
    episode_config_type: ClassVar[type] = DrivingDataEpisodes
    keyed_in_every_dataset = True

    def check_dataset_spec(self, spec: DataSpec) -> None:
        driver = spec.episode_config.driver
        if spec.perturbation.active and (driver.acceleration_noise > 0 or driver.steering_noise > 0):
            # The clean expert of the labels would carry the driver's own noise.
            raise ValueError("DatasetSpec.perturbation: with a perturbation the driver's own noise must be 0 "
                             "(the perturbation replaces it)")

    def episode_key_fields(self, config: DrivingDataEpisodes) -> dict[str, Any]:
        # Keyed as the fields were when they were DatasetSpec's own: start_spread only once set.
        fields = asdict(config)
        if not any(config.start_spread):
            del fields["start_spread"]
        return fields

    def dataset_key_extras(self, spec: DataSpec) -> dict[str, Any]:
        # The spec names its town family; the family's layout parameters make the towns. The
        # driver's code makes the demonstrations, and the stop-line rule their NLP parameters.
        return {"town_family": asdict(TOWN_FAMILIES[spec.episode_config.town_family]),
                "driver_revision": DRIVER_REVISION, "stop_line_revision": STOP_LINE_REVISION}

    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        driver = spec.episode_config.driver
        return DrivingEnvironment(data_route(spec, index)), RuleBasedDriver(replace(driver, seed=spec.seed * 7919 + index))

    def label_expert(self, spec: DataSpec, index: int) -> Controller:
        # The driver's own noise is part of its demonstrations, not of what it would do.
        return RuleBasedDriver(replace(spec.episode_config.driver, acceleration_noise=0.0, steering_noise=0.0))

    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        route, vehicle = _route(spec, episode), self.structure().vehicle
        frame = TownFrame(route.town, route, arclength_m, time_s, state, (vehicle.length, vehicle.width))
        return bev_raster(frame, spec.raster_spec)

    def expert(self) -> Controller:
        return RuleBasedDriver(DriverConfig())

    def tracker(self) -> Tracker:
        # The plan's acceleration is fed forward: the proportional speed loop alone applied about
        # 0.6 of a planned braking, and learned plans then ran red lights (docs/experiments.md, R19 and R20).
        return VehiclePidTracker(acceleration_feedforward=True, speed_lookahead_s=0.0)

    def gym_environment(self, seed: int, town_family: str = "train", town_seed: int = 0,
                        route_length_m: float = 200.0) -> Environment:
        return DrivingEnvironment(DrivingEpisode(town_family, town_seed, seed, route_length_m))

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        world = self.structure()
        return (np.array([world.acceleration_bounds[0], world.steering_bounds[0]]),
                np.array([world.acceleration_bounds[1], world.steering_bounds[1]]))

    def measurement_bounds(self, **options: Any) -> tuple[np.ndarray, np.ndarray]:
        v, a = 2.0 * self.structure().speed_limit, 50.0  # m/s and m/s^2 beyond anything the car reaches
        return np.array([-v, -v, -a, -a, 0.0]), np.array([v, v, a, a, v])

    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> DrivingRowMetrics:
        metrics = driving_episode_metrics(record)
        stop_lines = np.array([s_line for s_line, _ in env.route.stop_lines])
        return DrivingRowMetrics(
            failure=driving_failure(record, env.route.centreline, stop_lines, env.start_arclength_m),
            success=metrics.success, driving_score=metrics.driving_score,
            route_completion_percent=metrics.route_completion_percent,
            infraction_penalty_percent=100.0 * metrics.infraction_penalty, distance_km=metrics.distance_km,
            outside_lane_m=metrics.outside_lane_m, wrong_lane_m=metrics.wrong_lane_m,
            collision=metrics.infractions["collision_layout"] > 0,
            **{f"{name}_count": count for name, count in metrics.infractions.items()})

    def failed_episode_metrics(self) -> DrivingRowMetrics:
        return DrivingRowMetrics(PLANNER_ERROR, success=False, driving_score=0.0, route_completion_percent=0.0,
                                 infraction_penalty_percent=100.0, distance_km=0.0, outside_lane_m=0.0,
                                 wrong_lane_m=0.0, collision=False)


def data_route(spec: DataSpec, index: int) -> DrivingEpisode:
    """Route ``index`` of a driving data set: the spec's towns in turn, the route seeded from the spec,
    the car spawned within the spec's ``start_spread`` of the lane centre."""
    config = spec.episode_config
    lateral_m, heading_rad = 0.0, 0.0
    if any(config.start_spread):
        draw = np.random.default_rng([spec.seed, index, 2]).uniform(-1.0, 1.0, 2)
        lateral_m, heading_rad = (float(d * half) for d, half in zip(draw, config.start_spread))
    return DrivingEpisode(config.town_family, spec.seed + index % config.n_towns, spec.seed * 100_003 + index,
                          config.route_length_m, lateral_offset_m=lateral_m, heading_offset_rad=heading_rad)


@lru_cache(maxsize=64)
def _route(spec: DataSpec, index: int) -> Route:
    """The route of a data-set episode, built once per process (a data set redraws many frames of each)."""
    return data_route(spec, index).route()
