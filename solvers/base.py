"""The small base every backend plugs into, and the registry that names them."""

from __future__ import annotations

import importlib
import time
from dataclasses import replace
from abc import ABC, abstractmethod
from typing import Callable, Sequence

import numpy as np

from dcil_opt import NUMPY, Plan, Planner, ProblemInstance, SolveStatus, TrajectoryNLP
from dcil_opt.methods import METHODS
from dcil_opt.observation import ObservationSpec


class PlannerBase(ABC):
    """A backend: implements :meth:`_plan`; timing and the batched form come for free."""

    name: str = "planner"
    observation_spec: ObservationSpec | None = None  # the direct solvers observe the parameters only

    def plan(self, instance: ProblemInstance, warm_start: Plan | None = None) -> Plan:
        """Plan one step; ``solve_time_s`` is the wall time of this whole call."""
        started = time.perf_counter()
        plan = self._plan(instance, warm_start)
        elapsed = time.perf_counter() - started
        return replace(plan, solve_time_s=elapsed)

    def plan_batch(
        self, instances: Sequence[ProblemInstance], warm_starts: Sequence[Plan | None] | None = None
    ) -> list[Plan]:
        """One plan per instance (sequential here; batching backends override)."""
        warm_starts = warm_starts if warm_starts is not None else [None] * len(instances)
        if len(warm_starts) != len(instances):
            raise ValueError(f"got {len(warm_starts)} warm starts for {len(instances)} instances")
        return [self.plan(instance, warm) for instance, warm in zip(instances, warm_starts)]

    @abstractmethod
    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        """The backend's work; returns a Plan (its ``solve_time_s`` is overwritten)."""


def plan_vector(nlp: TrajectoryNLP, plan: Plan) -> np.ndarray:
    """A plan's trajectory as the NLP's y, checking it has the NLP's shape."""
    states, controls = np.asarray(plan.states, float), np.asarray(plan.controls, float)
    expected = ((nlp.horizon + 1, nlp.dynamics.n_x), (nlp.horizon, nlp.dynamics.n_u))
    if (states.shape, controls.shape) != expected:
        raise ValueError(
            f"warm start has states {states.shape} and controls {controls.shape}, "
            f"this structure needs {expected[0]} and {expected[1]}"
        )
    return nlp.variables.join(states, controls, NUMPY)


def default_guess(nlp: TrajectoryNLP, instance: ProblemInstance) -> np.ndarray:
    """y from holding the previous control over the horizon (dynamically consistent)."""
    controls = np.tile(instance.parameters["previous_control"], nlp.horizon)
    return np.asarray(nlp.casadi.completion(instance.initial_state, controls)).ravel()


def held_control_plan(instance: ProblemInstance, status: SolveStatus, diagnostics: dict | None = None) -> Plan:
    """The previous control held over the horizon, rolled out in NumPy (no CasADi function is
    built), with its violations measured: the plan of a call stopped before any solver answered."""
    nlp = instance.world.nlp()
    controls = np.tile(instance.parameters["previous_control"], (nlp.horizon, 1))
    states = nlp.unroll(instance.initial_state, controls, NUMPY)
    y = nlp.variables.join(states, controls, NUMPY)
    p = instance.parameter_vector
    return Plan(states, controls, status, objective=float(nlp.objective(y, p)),
                violations=nlp.violations(y, p), diagnostics=dict(diagnostics or {}))


PlannerFactory = Callable[..., Planner]
_REGISTRY: dict[str, PlannerFactory] = {}
# The catalogue's backends by the module that registers them on import: a name is imported only
# when asked for, so that ``python -m solvers ipopt`` loads no torch (learned planners).
# diagnostics["solver_status"] (the hybrid) or ["qp_status"] (the QP layer on a model) when the learned
# plan it starts from failed: no solve was run.
NOT_RUN = "not_run"

_BUILTIN_MODULES = {name: spec.backend_module for name, spec in METHODS.items() if spec.backend_module}
MODEL_METHODS = tuple(name for name, spec in METHODS.items() if spec.needs_model)  # a model is required
# A model is optional (qp: the safety layer on that model's plan, or on the warm start without one).
OPTIONAL_MODEL_METHODS = tuple(name for name, spec in METHODS.items() if spec.model_optional)


def register(name: str) -> Callable[[PlannerFactory], PlannerFactory]:
    """Register a planner factory under ``name`` (used by the CLI and the studies)."""

    def decorator(factory: PlannerFactory) -> PlannerFactory:
        if name in _REGISTRY:
            raise ValueError(f"planner {name!r} registered twice")
        _REGISTRY[name] = factory
        return factory

    return decorator


def available_planners() -> list[str]:
    """Every registered name, the built-ins included whether or not their module is loaded yet."""
    return sorted(set(_REGISTRY) | set(_BUILTIN_MODULES))


def make_planner(name: str, **options) -> Planner:
    """A planner by registered name; unknown names raise ``KeyError`` listing the known ones."""
    if name not in _REGISTRY and name in _BUILTIN_MODULES:
        importlib.import_module(_BUILTIN_MODULES[name])
    if name not in _REGISTRY:
        raise KeyError(f"unknown method {name!r}; available: {', '.join(available_planners())}")
    return _REGISTRY[name](**options)
