"""Backends, each a Planner, registered by name (``make_planner("ipopt")``)."""

from .base import PlannerBase, available_planners, make_planner, register
from .ipopt import IpoptOptions, IpoptPlanner, SoftConstraints
from .learned import MODEL_METHODS, HybridPlanner, LearnedPlanner, SafetyLayeredPlanner
from .qp import QpOptions, QpSafetyLayer

__all__ = [
    "PlannerBase", "available_planners", "make_planner", "register",
    "IpoptOptions", "IpoptPlanner", "SoftConstraints", "QpOptions", "QpSafetyLayer",
    "MODEL_METHODS", "HybridPlanner", "LearnedPlanner", "SafetyLayeredPlanner",
]
