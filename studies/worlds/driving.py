"""The driving world in the studies: profile sizes, closed-loop environments on the test towns."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from dcil_opt.losses import SoftLossConfig
from dcil_opt.networks import NetworkShape
from reports import MeanStd, Table, method_label
from sims.driving import DrivingEnvironment, DrivingEpisode
from sims.driving_suite import DrivingDataEpisodes
from sims.environment import Environment
from sims.raster import RasterSpec
from sims.town import offset_polyline

from ..framework.scenario import Scenario
from .base import ProfileSizes, StudyWorld


@dataclass(frozen=True)
class DrivingStart:
    """Where a driving scenario's route is and how the car is spawned on it (``Scenario.start``)."""

    town_seed: int = 0  # which test town
    route_length_m: float = 200.0
    lateral_offset_m: float = 0.0  # +4 m is the opposite lane's centre
    heading_offset_rad: float = 0.0
    start_speed: float = 0.0  # m/s

    def __post_init__(self) -> None:
        for name in ("route_length_m", "lateral_offset_m", "heading_offset_rad", "start_speed"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"Scenario.start.{name} must be finite, got {getattr(self, name)!r}")
        if self.route_length_m <= 0 or self.start_speed < 0:
            raise ValueError("Scenario.start: route_length_m must be > 0 m and start_speed >= 0 m/s, got "
                             f"{self.route_length_m!r} and {self.start_speed!r}")


class DrivingStudy(StudyWorld):
    name = "driving"
    start_type: ClassVar[type] = DrivingStart
    # The paper's SDE weights. Its controls are in m/s^2 and rad, where one std of the labels'
    # steering (0.088 rad) costs 1/246 of one of their acceleration (1.379 m/s^2) in the lambda_u
    # term, and a standing car's steering, which the positions do not pin down, was learnt badly
    # (launch steering 0.26-0.66 rad against the expert's 0.04): the steering's squared error is
    # weighed by 250 ~ (1.379 / 0.088)^2 (docs/experiments.md: arm W of "The current default at
    # three seeds" for DCIL, arm X after it for SL).
    loss: ClassVar[SoftLossConfig] = SoftLossConfig(lambda_g=5.0, lambda_h=5.0, lambda_u=1.0, control_weights=(1.0, 250.0))
    # Gradient descent on the driving penalty needs gamma_c < 2 / lambda_max in each control channel,
    # and the curvature differs 1000-fold between them: the largest eigenvalue of the Hessian's
    # steering block [delta (rad)] is 1.7e4-3e5 on smoke samples, its acceleration block's
    # [a (m/s^2)] up to 3e2. At the paper's one gamma of 1e-3 the five steps amplify errors ~1e10-fold
    # (gradient norm 1.4e9 against 7e3 without correction) and training diverges; one gamma of 1e-5
    # is stable but leaves the acceleration, so a plan across a stop line, almost where it was
    # (5 steps remove 15 % of the violation). So each channel gets gamma_c ~ 1 / lambda_max,c.
    correction_step = (3e-3, 1e-5)  # per control: a, delta
    # default: 120 expert routes sampled every 5th step, with the parameter features, then two
    # DAgger rounds of 60 routes each, driven by the model before (docs/experiments.md: R16 of "Why
    # the driving learners fail", "The steering weight for SL, a second DAgger round, ..." and "The
    # fixed default end to end"): at seeds 0-2, DCIL completed 34 of 36 route-seed pairs after
    # round 2 (31 after round 1, 13 after the first stage), SL 29 (26, 7). The same 120 routes
    # without DAgger (R14) gave SL 1 success in 12 test routes.
    sizes: ClassVar[dict[str, ProfileSizes]] = {"smoke": ProfileSizes(3, 4, 48, 3),
                                                "default": ProfileSizes(120, 5, 96, 10, dagger_episodes=60, dagger_rounds=2),
                                                "paper": ProfileSizes(120, 1, 192, 50)}
    metrics = ("success", "driving_score", "route_completion_percent", "infraction_penalty_percent",
               "collision", "distance_km", "planner_error")
    value_ranges = {"driving_score": (0.0, 100.0), "route_completion_percent": (0.0, 100.0),
                    "infraction_penalty_percent": (0.0, 100.0), "distance_km": (0.0, math.inf)}
    rate, score = "success", "driving_score"
    key_metrics = (("DS [%]", "driving_score"), ("RC [%]", "route_completion_percent"), ("success [%]", "success"),
                   ("collision [%]", "collision"))
    task_column = ("route compl. [%]", "route_completion_percent", 1.0)
    start_offset_label = "lateral offset [m]"
    robustness_caption = "the car spawned on the opposite lane"
    view_margin_m = 6.0
    headline = ("driving: driving score", "driving_score", 1.0)
    budget_quality = (("DS [%]", "driving_score", 1.0, True), ("success [%]", "success", 100.0, True))
    summary_columns = (("success", "success", 100.0), ("DS", "driving_score", 1.0), ("RC", "route_completion_percent", 1.0))
    paper_values = {"il": (36.0, 50.18), "dkm": (76.0, 76.69), "dkm-corr": (76.0, 87.66), "sl": (92.0, 96.09),
                    "dcil": (96.0, 97.40)}  # success, DS (paper Table II; its IL++ is not a method here)

    def raster(self, size_px: int) -> RasterSpec:
        # The paper's 38.4 m field of view, the ego 40/192 of the side above the bottom edge.
        return RasterSpec(size_px=size_px, px_per_m=size_px / 38.4, ego_row=size_px * (1 - 40 / 192))

    def network(self, profile: str) -> dict[str, Any]:
        if profile == "paper":
            return dict(network=NetworkShape("resnet", measurement_hidden=64, resnet_width=64, resnet_blocks=(2, 2, 2, 2)))
        return dict(network=NetworkShape("resnet", measurement_hidden=64, resnet_width=8 if profile == "smoke" else 16,
                                         resnet_blocks=(1, 1, 1, 1)), parameter_features=profile == "default")

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        return {"episode_config": DrivingDataEpisodes(route_length_m=80.0 if profile == "smoke" else 200.0)}

    def environment(self, scenario: Scenario) -> Environment:
        start = self.start_of(scenario)
        episode = DrivingEpisode("test", start.town_seed, scenario.seed, start.route_length_m, start.lateral_offset_m,
                                 start.heading_offset_rad, start.start_speed)
        return DrivingEnvironment(episode)

    def closed_loop_scenarios(self, profile: str) -> list[Scenario]:
        # The test routes of studies.tools.diagnose (where the profile's sizes were measured), each with the
        # world's own time limit: the route at half the speed limit plus 60 s.
        if profile == "smoke":
            return [self.scenario(0, time_limit_s=1.5, route_length_m=30.0)]
        routes, length = (12, 200.0) if profile == "default" else (25, 300.0)
        return [self.test_scenario(r, length_m=length) for r in range(routes)]

    def infeasible_starts(self, profile: str) -> list[Scenario]:
        if profile == "smoke":
            return [self.scenario(0, time_limit_s=1.0, route_length_m=40.0, lateral_offset_m=4.0)]
        if profile == "default":
            starts = [(0, 1.0, 0.0), (0, 2.0, 0.0), (0, 3.0, 0.0), (0, 4.0, 0.0), (1, 2.5, 0.3), (1, 4.0, -0.3)]
            limit, route = 8.0, 60.0
        else:
            starts = [(r, lat, yaw) for r in range(25) for lat in (1.0, 2.0, 3.0, 4.0) for yaw in (-0.3, 0.0, 0.3)]
            limit, route = 12.0, 100.0
        return [self.scenario(r, time_limit_s=limit, route_length_m=route, lateral_offset_m=lat, heading_offset_rad=yaw)
                for r, lat, yaw in starts]

    def start_offset(self, scenario: Scenario) -> float:
        return abs(self.start_of(scenario).lateral_offset_m)

    def figure_start(self, starts: Sequence[Scenario]) -> Scenario:
        # Of the starts equally far outside, the least turned.
        return max(starts, key=lambda s: (self.start_offset(s), -abs(self.start_of(s).heading_offset_rad)))

    def panel_scene(self, env: Environment) -> dict[str, Any]:
        route, half = env.route, env.town.config.lane_width_m / 2
        return {"boundaries": [route.right_boundary(), route.left_boundary(),
                               offset_polyline(route.centreline, 3 * half)]}

    def aggregate(self, rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        return per_km(rows)

    def closed_loop_table(self, section: Mapping[str, Any]) -> Table:
        rows = []
        for method, entry in section["methods"].items():
            m, rates = entry["metrics"], entry.get("aggregate") or per_km(entry["episodes"])
            rows.append((method_label(method), MeanStd.of(m["success"], 100.0), MeanStd.of(m["driving_score"]),
                         MeanStd.of(m["route_completion_percent"]), MeanStd.of(m["infraction_penalty_percent"]),
                         *[rates[f"{name}_per_km"] for name in INFRACTIONS]))
        return Table("table2_driving", "Closed loop, driving world on the unseen test town (paper Table II): success, "
                     "driving score, route completion, infraction penalty (%, ↑; mean ± std over routes and seeds) "
                     "and infractions per km driven (↓).",
                     ("method", "success [%]", "DS [%]", "RC [%]", "IP [%]", "coll. [/km]", "red [/km]",
                      "blocked [/km]", "outside [/km]", "wrong [/km]"), tuple(rows))

    def scenario_label(self, scenario: Scenario) -> str:
        start = self.start_of(scenario)
        return (f"driving-test{start.town_seed}-route{scenario.seed}-lat{start.lateral_offset_m:+.1f}"
                f"-yaw{start.heading_offset_rad:+.2f}")

    def test_scenario(self, index: int, time_limit_s: float | None = None, length_m: float | None = None) -> Scenario:
        return self.scenario(index, time_limit_s, town_seed=index % 2, route_length_m=200.0 if length_m is None else length_m)


INFRACTIONS = ("collision_layout", "red_light", "blocked", "outside_lane", "wrong_lane")  # Table II's order


def per_km(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Infractions per km driven over all of a method's routes (the paper's Table II rates)."""
    km = sum(r.get("distance_km", 0.0) for r in rows)
    return {f"{name}_per_km": (sum(r.get(f"{name}_count", 0) for r in rows) / km if km > 0 else float("nan"))
            for name in INFRACTIONS}
