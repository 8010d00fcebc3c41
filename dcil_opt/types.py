"""The contract between layers (docs/design.md §4): problem instances, plans, statuses and planners."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from .observation import Observation, ObservationSpec
from .transcription import TrajectoryNLP


@runtime_checkable
class Structure(Protocol):
    """What a problem instance needs of its world: a name and the NLP (``dcil_opt.worlds.World``
    is the one implementation; a protocol, so that this module does not import the worlds)."""

    name: str

    def nlp(self) -> TrajectoryNLP: ...


class SolveStatus(str, enum.Enum):
    """One status vocabulary for every backend. A failed solve is a status, never an exception."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"
    INFEASIBLE = "infeasible"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    NUMERICAL_ERROR = "numerical_error"
    FALLBACK = "fallback"

    @property
    def is_success(self) -> bool:
        return self in (SolveStatus.SOLVED, SolveStatus.SOLVED_INACCURATE)


@dataclass(frozen=True, eq=False)
class ProblemInstance:
    """One planning step: the world structure, the named parameter blocks of p, the observation.

    ``parameters`` maps every block of ``world.nlp().parameters`` to a float array of its shape;
    it is validated on construction (complete, right shapes, finite).
    """

    world: Structure
    parameters: Mapping[str, np.ndarray]
    observation: Observation | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.world, Structure):
            raise ValueError(f"ProblemInstance.world must be a World, got {type(self.world).__name__}")
        if not isinstance(self.parameters, Mapping):
            raise ValueError(f"ProblemInstance.parameters must be a mapping of blocks, got "
                             f"{type(self.parameters).__name__}")
        if self.observation is not None and not isinstance(self.observation, Observation):
            raise ValueError(f"ProblemInstance.observation must be an Observation or None, got "
                             f"{type(self.observation).__name__}")
        layout = self.world.nlp().parameters
        blocks = {}
        for name, block in layout.blocks.items():
            if name not in self.parameters:
                raise ValueError(f"ProblemInstance.parameters: missing block {name!r}")
            try:
                value = np.asarray(self.parameters[name], dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"ProblemInstance.parameters[{name!r}]: must be an array of numbers") from None
            if value.shape != block.shape:
                raise ValueError(
                    f"ProblemInstance.parameters[{name!r}]: shape {value.shape}, expected {block.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise ValueError(f"ProblemInstance.parameters[{name!r}]: must be finite")
            value.setflags(write=False)
            blocks[name] = value
        unknown = sorted(set(self.parameters) - set(layout.blocks))
        if unknown:
            raise ValueError(f"ProblemInstance.parameters: unknown blocks {unknown}")
        object.__setattr__(self, "parameters", blocks)

    @cached_property
    def parameter_vector(self) -> np.ndarray:
        """The flat p of this step (float64)."""
        return self.world.nlp().parameters.pack(self.parameters)

    @property
    def initial_state(self) -> np.ndarray:
        return self.parameters["initial_state"]

    @property
    def has_reference(self) -> bool:
        return bool(self.parameters["objective_weights"][0] > 0)


@dataclass(frozen=True)
class DualSolution:
    """Multipliers of an NLP solution, for warm starts (ordering: the solver's own)."""

    constraints: np.ndarray
    variables: np.ndarray


@dataclass(frozen=True)
class Plan:
    """A planner's answer for one step. ``violations`` holds the largest violation per constraint
    group plus ``dynamics`` (largest equality residual); ``solve_time_s`` is the wall time of the
    whole ``plan`` call, solver-internal times go into ``diagnostics``."""

    states: np.ndarray
    controls: np.ndarray
    status: SolveStatus
    iterations: int = 0
    solve_time_s: float = float("nan")
    objective: float = float("nan")
    violations: Mapping[str, float] = field(default_factory=dict)
    fallback_used: bool = False
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    dual: DualSolution | None = None

    @property
    def max_violation(self) -> float:
        """Largest inequality violation over all groups (the equality residual excluded)."""
        values = [v for name, v in self.violations.items() if name != "dynamics"]
        return max(values, default=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form of docs/design.md §10."""
        return {
            "status": self.status.value,
            "objective": _json_float(self.objective),
            "iterations": int(self.iterations),
            "solve_time_s": _json_float(self.solve_time_s),
            "states": np.asarray(self.states, float).tolist(),
            "controls": np.asarray(self.controls, float).tolist(),
            "max_violation": _json_float(self.max_violation),
            "violations": {name: _json_float(v) for name, v in self.violations.items()},
            "fallback_used": bool(self.fallback_used),
            "diagnostics": {name: _json_value(v) for name, v in self.diagnostics.items()},
        }


def _json_float(value: float) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


def _json_value(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _json_value(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _json_float(value)
    return value if value is None or isinstance(value, str) else str(value)


@runtime_checkable
class Planner(Protocol):
    """Anything that plans one step. The simulator depends on this protocol only.

    ``observation_spec`` declares what the planner observes: ``None`` for a planner that needs the
    NLP's parameters only (the direct solvers), or the raster and measurement of a learned model,
    which the simulator then renders for it.
    """

    name: str
    observation_spec: ObservationSpec | None

    def plan(self, instance: ProblemInstance, warm_start: Plan | None = None) -> Plan:
        """Plan one step; never raises on a failed solve (the status says it)."""
        ...

    def plan_batch(
        self, instances: Sequence[ProblemInstance], warm_starts: Sequence[Plan | None] | None = None
    ) -> list[Plan]:
        """Plan many steps; one status per element."""
        ...
