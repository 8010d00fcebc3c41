"""L1 slacks on inequality groups, shared by the NLP solvers' soft variants (``ipopt-soft``,
``fatrop-soft``): which rows get a slack, at what price, and how a solution reports them.

Every inequality of a softened group gets a slack s >= 0, the row becomes g - s <= 0 and the
objective gains ``weight * s``: an exact penalty, so with weights above the optimal multipliers a
feasible problem keeps its hard solution.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from dcil_opt import TrajectoryNLP


@dataclass(frozen=True)
class SoftConstraints:
    """L1 slack weights per inequality group (cost per unit of violation); groups not listed use
    ``default_weight``; groups in ``hard`` keep no slack. Actuator limits stay hard by default:
    they involve the controls only, so they can always be met."""

    weights: Mapping[str, float] = field(default_factory=dict)
    default_weight: float = 1.0e3
    hard: frozenset[str] = frozenset({"control_bounds"})

    def weight(self, group: str) -> float | None:
        if group in self.hard:
            return None
        weight = float(self.weights.get(group, self.default_weight))
        if not (np.isfinite(weight) and weight > 0):
            raise ValueError(f"SoftConstraints weight of {group!r} must be > 0, got {weight}")
        return weight

    def key(self) -> tuple:
        """A hashable summary (compiled solvers are shared per options and slacks)."""
        return tuple(sorted(self.weights.items())), self.default_weight, tuple(sorted(self.hard))


@dataclass(frozen=True)
class SlackLayout:
    """The slacks of one NLP: the inequality row of each, its price, and each group's range."""

    rows: np.ndarray  # inequality index of every slack
    weights: np.ndarray
    groups: dict[str, slice]  # positions of each softened group's slacks

    @classmethod
    def of(cls, nlp: TrajectoryNLP, soft: SoftConstraints | None) -> SlackLayout:
        """The slacks ``soft`` gives ``nlp`` (none without it)."""
        groups: dict[str, slice] = {}
        rows: list[int] = []
        weights: list[float] = []
        for name, part in nlp.group_slices.items():
            weight = soft.weight(name) if soft is not None else None
            if weight is None or part.stop == part.start:
                continue
            groups[name] = slice(len(rows), len(rows) + part.stop - part.start)
            rows.extend(range(part.start, part.stop))
            weights.extend([weight] * (part.stop - part.start))
        return cls(np.asarray(rows, dtype=int), np.asarray(weights, dtype=float), groups)

    @property
    def size(self) -> int:
        return int(self.rows.size)

    def initial(self, nlp: TrajectoryNLP, y: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Slacks at which a guess y meets every softened row (g - s <= 0)."""
        if not self.size:
            return np.zeros(0)
        g = np.asarray(nlp.casadi.inequalities(y, p)).ravel()
        return np.maximum(g[self.rows], 0.0)

    def penalty(self, slack: np.ndarray) -> float:
        return float(self.weights @ slack)

    def diagnostics(self, slack: np.ndarray) -> dict[str, Any]:
        """Largest and summed slack per group (clipped at 0: interior-point solvers relax bounds by
        ~1e-8) and the penalty (of the solver's own slacks: the one its objective includes)."""
        if not self.groups:
            return {}
        clipped = np.maximum(slack, 0.0)
        return {"slack_max": {n: float(clipped[s].max()) for n, s in self.groups.items()},
                "slack_sum": {n: float(clipped[s].sum()) for n, s in self.groups.items()},
                "penalty": self.penalty(slack)}
