"""A closed-loop start of the studies: which world, episode or route, and how the ego is spawned.

One dataclass for every world (its fields are written into results.json as they are); what a
field means for a world, and the environment it makes, is that world's suite (``studies.worlds``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dcil_opt import WORLDS


@dataclass(frozen=True)
class Scenario:
    """One closed-loop start (lengths in m, angles in rad, times in s)."""

    world: str  # a world of dcil_opt.WORLDS (its suite: studies.worlds)
    seed: int  # robot: the episode's seed; driving: the route's seed
    town_seed: int = 0  # driving: which test town
    route_length_m: float = 200.0  # driving
    lateral_offset_m: float = 0.0  # driving: +4 m is the opposite lane's centre
    heading_offset_rad: float = 0.0  # driving
    start_speed: float = 0.0  # driving, m/s
    margin_depth_m: float = 0.0  # robot: start this deep inside an added obstacle's safety margin
    time_limit_s: float | None = None  # None: the world's own limit

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise ValueError(f"Scenario.world must be one of {', '.join(map(repr, WORLDS))}, got {self.world!r}")
        numbers = {"route_length_m": self.route_length_m, "lateral_offset_m": self.lateral_offset_m,
                   "heading_offset_rad": self.heading_offset_rad, "start_speed": self.start_speed,
                   "margin_depth_m": self.margin_depth_m}
        for name, value in numbers.items():
            if not np.isfinite(value):
                raise ValueError(f"Scenario.{name} must be finite, got {value!r}")
        if self.route_length_m <= 0 or self.start_speed < 0 or self.margin_depth_m < 0:
            raise ValueError("Scenario: route_length_m must be > 0 m, start_speed and margin_depth_m >= 0")
        if self.time_limit_s is not None and not (np.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise ValueError(f"Scenario.time_limit_s must be > 0 s or None, got {self.time_limit_s!r}")
