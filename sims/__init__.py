"""Worlds, closed-loop simulator, experts, rasters, metrics, data sets and gymnasium wrappers.

``sims`` depends on ``dcil_opt`` only; the simulator drives any object with the ``Planner``
interface. Importing it registers one gymnasium id per world of ``sims.worlds.SIM_WORLDS``:
``dcil/RobotNavigation-v0``, ``dcil/Driving-v0`` and ``dcil/Parking-v0``.
"""

from .driving import DrivingEnvironment, DrivingEnvironmentConfig, DrivingEpisode
from .environment import Environment, EpisodeRecord, Outcome, StepRecord
from .gym_envs import ENVIRONMENT_IDS, register_environments
from .robot import RobotEnvironment, RobotEnvironmentConfig, RobotEpisode, RobotEpisodeConfig, generate_robot_episode
from .simulator import (
    ControlMode,
    FailurePolicy,
    PlannerController,
    SimulatorConfig,
    run_episode,
)
from .town import TOWN_FAMILIES, Route, Town, generate_town, make_route
from .trackers import UnicycleFlatnessTracker, VehiclePidTracker

register_environments()

__all__ = [
    "DrivingEnvironment", "DrivingEnvironmentConfig", "DrivingEpisode",
    "Environment", "EpisodeRecord", "Outcome", "StepRecord",
    "ENVIRONMENT_IDS", "register_environments",
    "RobotEnvironment", "RobotEnvironmentConfig", "RobotEpisode", "RobotEpisodeConfig", "generate_robot_episode",
    "ControlMode", "FailurePolicy", "PlannerController", "SimulatorConfig", "run_episode",
    "TOWN_FAMILIES", "Route", "Town", "generate_town", "make_route",
    "UnicycleFlatnessTracker", "VehiclePidTracker",
]
