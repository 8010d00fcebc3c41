"""The budget knob of each planning method: what bounds the work of one step, and its levels.

Derived from the method catalogue, so a new method gets its knob from its row: a method whose
planner takes solver options (IPOPT, FATROP, the QP layer, the hybrids) is bounded by their
iteration cap ``max_iter``; a learned method that corrects its plans (DCIL, DKM≤), by its number of
correction steps. IL, SL and DKM have no knob: a forward pass (and DKM's completion) costs what it
costs. :func:`budgeted_planner_options` turns a level into the planner's keyword arguments.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

from dcil_opt.methods import Family, SolverOptions, method_spec


@dataclass(frozen=True)
class BudgetKnob:
    """One method's knob: its name in reports, its unit and its levels per profile (ascending)."""

    name: str
    unit: str
    levels: Mapping[str, tuple[int, ...]]  # profile -> levels

    def levels_of(self, profile: str) -> tuple[int, ...]:
        """The levels the budget study runs at ``profile``."""
        return self.levels[profile]


# The direct solvers' caps: from two iterations (a plan barely moved from its warm start) up to the
# studies' own cap (60, STUDY_IPOPT). A step stopped by its cap is a failed step, as in every study.
# The default profile has five levels of the solvers' (their driving episodes are most of its time).
SOLVER_ITERATIONS = BudgetKnob("max_iter", "iterations", {
    "smoke": (2, 60), "default": (2, 5, 10, 20, 60), "paper": (2, 3, 5, 10, 20, 60)})
# The hybrids' solver starts at DCIL's plan: 0 iterations is DCIL's plan as the fallback, at the
# hybrid's cost (its solver called and stopped at once); 60 is the closed-loop study's. No level 1:
# FATROP cannot stop after exactly one iteration (solvers.fatrop.fatrop_iteration_limit).
HYBRID_ITERATIONS = BudgetKnob("max_iter after DCIL", "iterations", {
    "smoke": (0, 10), "default": (0, 2, 5, 10, 60), "paper": (0, 2, 3, 5, 10, 60)})
# The QP layer's cap on its active-set iterations (DAQP, which counts its last optimality check: a
# solve of k iterations needs a cap of k + 1; the studies' cap is 2000).
QP_ITERATIONS = BudgetKnob("QP max_iter", "iterations", {
    "smoke": (1, 2000), "default": (1, 3, 10, 30, 100, 2000), "paper": (1, 3, 10, 30, 100, 2000)})
# Gradient steps of the correction after the network and the completion (the studies train with 5).
CORRECTION_STEPS = BudgetKnob("correction steps", "steps", {
    "smoke": (0, 5), "default": (0, 1, 2, 5, 10, 20), "paper": (0, 1, 2, 5, 10, 20)})


def budget_knob(method: str) -> BudgetKnob | None:
    """The knob of ``method`` (a catalogue name), or None for a method without one."""
    spec = method_spec(method)
    if spec.options is SolverOptions.QP:
        return QP_ITERATIONS
    if spec.options is not SolverOptions.NONE:
        return HYBRID_ITERATIONS if spec.family is Family.HYBRID else SOLVER_ITERATIONS
    if spec.corrects:
        return CORRECTION_STEPS
    return None


def check_budget(method: str, level: Any, field: str = "budget") -> BudgetKnob:
    """The knob of ``method`` if ``level`` can be one of its levels (an integer >= 0); else
    ``ValueError`` naming ``field``."""
    knob = budget_knob(method)
    if knob is None:
        raise ValueError(f"{field}: method {method!r} has no budget knob")
    if isinstance(level, bool) or not isinstance(level, int) or level < 0:
        raise ValueError(f"{field}: must be an integer >= 0, got {level!r}")
    return knob


def budgeted_planner_options(method: str, level: int, options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` (keyword arguments of ``solvers.make_planner``; ``options=`` the solver's options
    dataclass, if the method takes one) with ``method``'s knob set to ``level``."""
    knob = check_budget(method, level)
    if knob is CORRECTION_STEPS:
        return {**options, "correction_steps": level}
    if "options" not in options:
        raise ValueError(f"budget: method {method!r} is bounded by its solver options, and none were given")
    return {**options, "options": replace(options["options"], max_iter=level)}
