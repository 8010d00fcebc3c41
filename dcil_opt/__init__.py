"""dcil_opt: one parametric trajectory NLP, written once, evaluated by CasADi, torch and NumPy."""

from .constraints import (
    ConstraintGroup,
    ControlBounds,
    ControlRateBounds,
    LaneCorridor,
    ObstacleClearance,
    StateBound,
    StateBounds,
    StopLine,
    Trajectory,
)
from .dynamics import Dynamics, KinematicBicycle, Unicycle
from .geometry import Footprint
from .instance import instance_to_json, load_instance, parse_instance
from .ops import CASADI, NUMPY, TORCH, ArrayOps
from .parameters import ParameterBlock, ParameterLayout, TrajectoryLayout
from .transcription import TrajectoryNLP
from .types import DualSolution, Observation, Plan, Planner, ProblemInstance, SolveStatus
from .validation import InstanceError
from .worlds import WORLDS, DrivingWorld, RobotWorld, World

__all__ = [
    "ArrayOps", "CASADI", "NUMPY", "TORCH",
    "ConstraintGroup", "ControlBounds", "ControlRateBounds", "LaneCorridor", "ObstacleClearance",
    "StateBound", "StateBounds", "StopLine", "Trajectory",
    "Dynamics", "KinematicBicycle", "Unicycle", "Footprint",
    "ParameterBlock", "ParameterLayout", "TrajectoryLayout", "TrajectoryNLP",
    "DualSolution", "Observation", "Plan", "Planner", "ProblemInstance", "SolveStatus",
    "InstanceError", "instance_to_json", "load_instance", "parse_instance",
    "WORLDS", "World", "RobotWorld", "DrivingWorld",
]
