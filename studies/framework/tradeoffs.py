"""Quality against compute, from a study's budget levels: each level's pooled step times and
fallbacks, the Pareto front, which level is ahead at a step-time budget, and a hybrid's level
against the best direct solver no slower than it (the budget study, ``studies.budget``).

A level is one method at one level of its knob, named ``METHOD@LEVEL`` (``METHOD`` alone without a
knob), and is an entry of a world's ``methods`` in the results document (``worlds_section``), with
``budget`` added by :func:`level_summary`. Two levels are compared on the same episodes, paired by
(training seed, episode); a method that plans without a trained model gives one row per episode,
which pairs with every training seed of the other level.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from dcil_opt.methods import Family, method_spec

from ..worlds import study_world
from .budgets import budget_knob
from .episodes import MODEL_OF, EpisodeResult
from .pairing import keyed_rows, paired_metrics
from .results import Summary


def level_key(method: str, budget: int | None) -> str:
    """A level's name in results.json: ``METHOD@LEVEL``, or the method alone without a knob."""
    return method if budget is None else f"{method}@{budget}"


def split_level_key(key: str) -> tuple[str, int | None]:
    """The method and the level of a :func:`level_key`."""
    method, _, level = key.partition("@")
    return method, int(level) if level else None


def level_summary(method: str, budget: int | None, results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """A level's knob, steps and fallbacks, and under ``timing`` the p50 and p95 of the planner's
    wall time per step pooled over all its episodes' steps (not a median of the episodes' medians)."""
    knob = budget_knob(method)
    times = np.concatenate([r.trace.solve_ms for r in results]) if results else np.zeros(0)
    steps = sum(int(r.row["steps"]) for r in results)
    fallbacks = sum(int(r.row["failed_steps"]) for r in results)
    iterations = [r.row["max_iterations"] for r in results if r.row.get("max_iterations") is not None]
    return {"method": method, "knob": None if knob is None else knob.name, "unit": None if knob is None else knob.unit,
            "level": budget, "episodes": len(results), "steps": steps, "fallback_steps": fallbacks,
            "fallback_percent": 100.0 * fallbacks / steps if steps else None,
            "max_iterations": max(iterations, default=None),
            "timing": {"step_ms_p50": float(np.percentile(times, 50)) if times.size else None,
                       "step_ms_p95": float(np.percentile(times, 95)) if times.size else None}}


def pareto_front(points: Sequence[tuple[float, float]], higher_is_better: bool) -> list[int]:
    """Indices of the points that no other point beats in both cost (x, lower is better) and
    quality (y), in ascending x; points with a NaN coordinate are never on it."""
    finite = [i for i, (x, y) in enumerate(points) if np.isfinite(x) and np.isfinite(y)]
    sign = 1.0 if higher_is_better else -1.0
    # Ascending cost, the better quality first among equal costs: a point is on the front when it
    # is strictly better than every cheaper (or equally cheap) point before it.
    order = sorted(finite, key=lambda i: (points[i][0], -sign * points[i][1]))
    front, best = [], -np.inf
    for i in order:
        if sign * points[i][1] > best:
            front.append(i)
            best = sign * points[i][1]
    return front


def quality(world: str, level: Mapping[str, Any], index: int = 0) -> float:
    """A level's quality metric ``index`` of the world's ``budget_quality`` (its headline by
    default), scaled as reported; NaN where undefined."""
    _, metric, scale, _ = study_world(world).budget_quality[index]
    mean = (level["metrics"].get(metric) or {}).get("mean")
    return float("nan") if mean is None else mean * scale


def step_ms_p50(level: Mapping[str, Any]) -> float:
    """A level's p50 planner time per step [ms]; NaN without a planned step."""
    value = level["budget"]["timing"]["step_ms_p50"]
    return float("nan") if value is None else value


def mark_pareto_fronts(world: str, levels: Mapping[str, Any]) -> None:
    """Each level's ``budget["timing"]["pareto"]``: the quality metrics on whose front it is."""
    keys = list(levels)
    for level in levels.values():
        level["budget"]["timing"]["pareto"] = []
    for index, (_, metric, _, higher) in enumerate(study_world(world).budget_quality):
        points = [(step_ms_p50(levels[k]), quality(world, levels[k], index)) for k in keys]
        for i in pareto_front(points, higher):
            levels[keys[i]]["budget"]["timing"]["pareto"].append(metric)


def level_difference(treatment: Mapping[str, Any], control: Mapping[str, Any], metric: str) -> Summary:
    """``treatment - control`` in ``metric`` over the episodes both levels drove, paired by
    training seed and episode (a method without a trained model pairs with every seed)."""
    rows = [*treatment["episodes"], *control["episodes"]]
    seeds = sorted({int(row["seed"]) for row in rows})
    return paired_metrics(_keyed(treatment["episodes"], seeds), _keyed(control["episodes"], seeds), [metric])[metric]


def _keyed(rows: Sequence[Mapping[str, Any]], seeds: Sequence[int]) -> dict[tuple[int, str], Mapping[str, Any]]:
    keyed = keyed_rows(rows)
    if rows and rows[0]["planner"] not in MODEL_OF:  # the same plan whatever the training seed
        keyed = {(seed, episode): row for (_, episode), row in keyed.items() for seed in seeds}
    return keyed


def ahead_at(world: str, levels: Mapping[str, Any], limits_ms: Sequence[float]) -> dict[str, Any]:
    """Per step-time budget T [ms] of ``limits_ms``: of the levels with a p50 step time of at most
    T, the best in the world's headline quality (the cheaper among equals), the best level of any
    other method, and their paired difference; None where no level is that fast."""
    _, metric, scale, higher = study_world(world).budget_quality[0]
    sign = 1.0 if higher else -1.0
    answers: dict[str, Any] = {}
    for limit in limits_ms:
        within = [k for k, level in levels.items()
                  if step_ms_p50(level) <= limit and np.isfinite(quality(world, level))]
        ranked = sorted(within, key=lambda k: (-sign * quality(world, levels[k]), step_ms_p50(levels[k])))
        if not ranked:
            answers[f"{limit:g}"] = None
            continue
        best = ranked[0]
        runner_up = next((k for k in ranked if split_level_key(k)[0] != split_level_key(best)[0]), None)
        difference = None if runner_up is None else level_difference(levels[best], levels[runner_up], metric)
        answers[f"{limit:g}"] = {"best": best, "runner_up": runner_up, "metric": metric, "scale": scale,
                                 "best_minus_runner_up": difference}
    return answers


def warm_start_against_direct(world: str, levels: Mapping[str, Any]) -> dict[str, Any]:
    """Each hybrid level against the direct-solver level best in the headline quality among those
    whose p50 step time is at most the hybrid's (the same time spent on solver iterations from the
    solver's own start): ``hybrid - direct``, paired; ``direct`` None where none is as fast."""
    _, metric, scale, higher = study_world(world).budget_quality[0]
    sign = 1.0 if higher else -1.0
    direct = [k for k, level in levels.items() if method_spec(split_level_key(k)[0]).family is Family.DIRECT
              and np.isfinite(quality(world, level))]
    comparisons: dict[str, Any] = {}
    for key, level in levels.items():
        if method_spec(split_level_key(key)[0]).family is not Family.HYBRID or not np.isfinite(step_ms_p50(level)):
            continue
        affordable = [k for k in direct if step_ms_p50(levels[k]) <= step_ms_p50(level)]
        rival = max(affordable, key=lambda k: sign * quality(world, levels[k]), default=None)
        difference = None if rival is None else level_difference(level, levels[rival], metric)
        comparisons[key] = {"direct": rival, "metric": metric, "scale": scale, "hybrid_minus_direct": difference}
    return comparisons
