"""An episode's result as a typed record: the fields every world shares and the world's own
metrics (its suite's ``metrics_type``), serialised once into the row that results.json holds.

A finished episode and one that ended in a planner error before it began have the same fields;
the second also carries the error's message. ``studies/framework/results.schema.json`` checks the rows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from sims.worlds import sim_world

from .scenario import Scenario


@dataclass(frozen=True)
class EpisodeTiming:
    """Wall time of the episode and its planner's per-step solve times (ms; None without a planner)."""

    wall_s: float
    solve_ms_p50: float | None
    solve_ms_p95: float | None


@dataclass(frozen=True)
class EpisodeRow:
    """One closed-loop episode of a study (lengths in m, times in s)."""

    episode_id: str  # the scenario's label
    seed: int  # the training seed of the models
    method: str  # METHOD or METHOD/VARIANT
    planner: str  # the method's catalogue name
    world: str
    scenario: Scenario
    outcome: str  # sims.environment.Outcome
    steps: int
    duration_s: float
    first_status: str  # the first step's SolveStatus, "expert" or "error"
    first_step_infeasible: bool
    first_step_failed: bool
    failed_steps: int  # steps whose plan failed (the failure policy applied)
    infeasible_steps: int
    planner_error: bool  # the episode ended in a planner error (its message: error)
    start_violation_m: float  # outside the NLP's feasible set of positions at the start
    max_violation_m: float
    integrated_violation_m_s: float
    recovered: bool
    time_to_recover_s: float | None
    timing: EpisodeTiming
    metrics: Any  # the world's record: sim_world(world).metrics_type
    max_iterations: int | None = None  # the most iterations (or correction steps) of one step's plan; None: no planner
    budget: int | None = None  # the level of the method's budget knob (the budget study); None: the study's
    error: str | None = None

    def __post_init__(self) -> None:
        expected = sim_world(self.world).metrics_type
        if type(self.metrics) is not expected:
            raise TypeError(f"EpisodeRow.metrics of a {self.world} episode must be {expected.__name__}, "
                            f"got {type(self.metrics).__name__}")

    def as_row(self) -> dict[str, Any]:
        """The JSON-ready row: the shared fields, then the world's metrics flattened into it; the
        error's message only where there is one."""
        row: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "metrics":
                row.update(dataclasses.asdict(value))
            elif field.name == "error":
                if value is not None:
                    row["error"] = value
            elif field.name == "scenario":
                row["scenario"] = value.as_record()
            else:
                row[field.name] = dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
        return row
