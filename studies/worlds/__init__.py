"""The studies' world registry: one :class:`~studies.worlds.base.StudyWorld` per world of
``dcil_opt.WORLDS``. A new world adds its suite here (and one in ``sims.worlds``)."""

from __future__ import annotations

from .base import ProfileSizes, StudyWorld
from .driving import DrivingStudy
from .parking import ParkingStudy
from .robot import RobotStudy

STUDY_WORLDS: dict[str, StudyWorld] = {suite.name: suite for suite in (RobotStudy(), DrivingStudy(), ParkingStudy())}


def study_world(name: str) -> StudyWorld:
    """The suite of world ``name``; unknown names raise ``ValueError`` listing the known ones."""
    if name not in STUDY_WORLDS:
        raise ValueError(f"world: unknown world {name!r}; expected one of {', '.join(STUDY_WORLDS)}")
    return STUDY_WORLDS[name]


__all__ = ["STUDY_WORLDS", "StudyWorld", "ProfileSizes", "study_world"]
