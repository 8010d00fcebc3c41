"""A closed-loop start of the studies: which world, episode or route, and how the ego is spawned.

The fields every world shares are here; what is the world's own (a route's town and length, an
offset from the lane, a depth inside an obstacle's margin) is its ``start``, a frozen dataclass of
the world's suite (``StudyWorld.start_type`` in ``studies.worlds``), which also says what the
fields mean and builds the environment.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from dcil_opt import WORLDS

# The start fields results.json has held in every scenario row since the two original worlds'
# fields were Scenario's own, with their defaults then: a row keeps them all (another world's at
# these defaults), so that rows compare with earlier runs'. A world's own fields follow them.
RECORD_FIELDS: dict[str, Any] = {"town_seed": 0, "route_length_m": 200.0, "lateral_offset_m": 0.0,
                                 "heading_offset_rad": 0.0, "start_speed": 0.0, "margin_depth_m": 0.0}


@dataclass(frozen=True)
class Scenario:
    """One closed-loop start (times in s)."""

    world: str  # a world of dcil_opt.WORLDS (its suite: studies.worlds)
    seed: int  # the episode's or the route's seed
    start: Any  # the world's own start fields: an instance of its suite's start_type
    time_limit_s: float | None = None  # None: the world's own limit

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise ValueError(f"Scenario.world must be one of {', '.join(map(repr, WORLDS))}, got {self.world!r}")
        if not dataclasses.is_dataclass(self.start) or isinstance(self.start, type):
            raise ValueError(f"Scenario.start must be the world's start (a dataclass instance), got {self.start!r}")
        if self.time_limit_s is not None and not (np.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise ValueError(f"Scenario.time_limit_s must be > 0 s or None, got {self.time_limit_s!r}")

    def as_record(self) -> dict[str, Any]:
        """The scenario as results.json holds it: world, seed, the start fields flat
        (:data:`RECORD_FIELDS` first), the time limit."""
        return {"world": self.world, "seed": self.seed, **RECORD_FIELDS, **dataclasses.asdict(self.start),
                "time_limit_s": self.time_limit_s}
