"""The worlds' NLP structures, task costs and instance schemas, shared by every layer."""

from .base import World
from .driving import DrivingWorld
from .robot import RobotWorld

WORLDS: dict[str, type[World]] = {RobotWorld.name: RobotWorld, DrivingWorld.name: DrivingWorld}

__all__ = ["World", "RobotWorld", "DrivingWorld", "WORLDS"]
