"""Backends, each a Planner, registered by name (``make_planner("ipopt")``).

The classes below are imported on first use: the learned planners need torch and the QP layer
cvxpy, which a direct solve never loads.
"""

from __future__ import annotations

import importlib
from typing import Any

from .base import MODEL_METHODS, OPTIONAL_MODEL_METHODS, PlannerBase, available_planners, make_planner, register

_LAZY = {
    "IpoptOptions": "solvers.ipopt", "IpoptPlanner": "solvers.ipopt", "SoftConstraints": "solvers.soft",
    "FatropOptions": "solvers.fatrop", "FatropPlanner": "solvers.fatrop",
    "QpOptions": "solvers.qp", "QpSafetyLayer": "solvers.qp",
    "HybridPlanner": "solvers.learned", "LearnedPlanner": "solvers.learned", "SafetyLayeredPlanner": "solvers.qp",
}

__all__ = ["PlannerBase", "available_planners", "make_planner", "register", "MODEL_METHODS",
           "OPTIONAL_MODEL_METHODS", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'solvers' has no attribute {name!r}")
