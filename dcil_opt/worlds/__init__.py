"""The worlds' NLP structures, task costs and instance schemas, shared by every layer."""

from .base import World
from .driving import DrivingWorld
from .parking import ParkingWorld
from .robot import RobotWorld

WORLDS: dict[str, type[World]] = {world.name: world for world in (RobotWorld, DrivingWorld, ParkingWorld)}

__all__ = ["World", "RobotWorld", "DrivingWorld", "ParkingWorld", "WORLDS"]
