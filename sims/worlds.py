"""The simulator layer's world registry: one :class:`~sims.world_suite.SimWorld` per world of
``dcil_opt.WORLDS``. A new world adds its suite here."""

from __future__ import annotations

from .driving_suite import DrivingSim
from .parking_suite import ParkingSim
from .robot_suite import RobotSim
from .world_suite import SimWorld

SIM_WORLDS: dict[str, SimWorld] = {suite.name: suite for suite in (RobotSim(), DrivingSim(), ParkingSim())}


def sim_world(name: str) -> SimWorld:
    """The suite of world ``name``; unknown names raise ``ValueError`` listing the known ones."""
    if name not in SIM_WORLDS:
        raise ValueError(f"world: unknown world {name!r}; expected one of {', '.join(SIM_WORLDS)}")
    return SIM_WORLDS[name]
