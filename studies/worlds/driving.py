"""The driving world in the studies: profile sizes, closed-loop environments on the test towns."""

from __future__ import annotations

from typing import Any, ClassVar

from dcil_opt.losses import SoftLossConfig
from sims.driving import DrivingEnvironment, DrivingEpisode
from sims.environment import Environment
from sims.raster import RasterSpec

from ..scenario import Scenario
from .base import ProfileSizes, StudyWorld


class DrivingStudy(StudyWorld):
    name = "driving"
    loss: ClassVar[SoftLossConfig] = SoftLossConfig(lambda_g=5.0, lambda_h=5.0, lambda_u=1.0)  # paper SDE
    # Gradient descent on the driving penalty needs gamma < 2 / lambda_max, and the largest
    # eigenvalue of its Hessian in the controls [a (m/s^2), delta (rad)] is 1.7e4-1.1e5 on smoke
    # samples: at the paper's 1e-3 the five steps amplify errors ~1e10-fold (gradient norm 1.4e9
    # against 7e3 without correction) and training diverges. 1e-5 keeps gamma * lambda_max near 1.
    correction_step = 1e-5
    sizes: ClassVar[dict[str, ProfileSizes]] = {"smoke": ProfileSizes(3, 4, 48, 3),
                                                "default": ProfileSizes(12, 2, 96, 10),
                                                "paper": ProfileSizes(120, 1, 192, 50)}
    metrics = ("success", "driving_score", "route_completion_percent", "infraction_penalty_percent",
               "collision", "distance_km", "planner_error")
    rate, score = "success", "driving_score"

    def raster(self, size_px: int) -> RasterSpec:
        # The paper's 38.4 m field of view, the ego 40/192 of the side above the bottom edge.
        return RasterSpec(size_px=size_px, px_per_m=size_px / 38.4, ego_row=size_px * (1 - 40 / 192))

    def network(self, profile: str) -> dict[str, Any]:
        if profile == "paper":
            return dict(encoder="resnet", measurement_hidden=64, resnet_width=64, resnet_blocks=(2, 2, 2, 2))
        return dict(encoder="resnet", measurement_hidden=64, resnet_width=8 if profile == "smoke" else 16,
                    resnet_blocks=(1, 1, 1, 1))

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        return {"route_length_m": 80.0 if profile == "smoke" else 200.0}

    def environment(self, scenario: Scenario) -> Environment:
        episode = DrivingEpisode("test", scenario.town_seed, scenario.seed, scenario.route_length_m,
                                 scenario.lateral_offset_m, scenario.heading_offset_rad, scenario.start_speed)
        return DrivingEnvironment(episode)

    def scenario_label(self, scenario: Scenario) -> str:
        return (f"driving-test{scenario.town_seed}-route{scenario.seed}-lat{scenario.lateral_offset_m:+.1f}"
                f"-yaw{scenario.heading_offset_rad:+.2f}")

    def test_scenario(self, index: int, time_limit_s: float | None = None, length_m: float | None = None) -> Scenario:
        return Scenario("driving", index, town_seed=index % 2, route_length_m=200.0 if length_m is None else length_m,
                        time_limit_s=time_limit_s)
