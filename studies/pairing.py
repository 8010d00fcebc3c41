"""Paired differences between two arms of a study, episode by episode: the loss ablation's
squared - unsquared norm, the closed loop's reference method - every other trained planner.

Two arms are paired by (training seed, episode): both ran the same start with models of the same
seed, so the pair's difference removes what the episode and the seed's data contribute to both.
Rates get Newcombe's paired interval, other metrics the Student-t interval on the differences
(:func:`studies.results.paired_difference`).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from reports import Interval, Table, method_label

from .results import Summary, paired_difference
from .worlds import study_world

RATE_METRICS = ("goal_reached", "collision", "success")  # booleans: reported in percentage points
Comparison = Mapping[str, Mapping[str, Summary]]  # method -> metric -> paired summary


def paired_metrics(treatment: Sequence[Mapping[str, Any]], control: Sequence[Mapping[str, Any]],
                   metrics: Sequence[str]) -> dict[str, Summary]:
    """``treatment - control`` of each metric over the episodes both arms ran, paired by training
    seed and episode (an episode only one arm ran is left out). The rows' values go in as they
    are, so a rate's booleans get the paired interval for proportions."""
    by_key = [{(row["seed"], row["episode_id"]): row for row in rows} for rows in (treatment, control)]
    keys = sorted(set(by_key[0]) & set(by_key[1]))
    return {metric: paired_difference([by_key[0][k].get(metric) for k in keys], [by_key[1][k].get(metric) for k in keys])
            for metric in metrics}


def key_metrics(world: str) -> tuple[str, ...]:
    """The metrics a world's paired differences are taken on, its headline first (the world's suite's)."""
    return tuple(metric for _, metric in study_world(world).key_metrics)


def metric_scale(metric: str) -> float:
    return 100.0 if metric in RATE_METRICS else 1.0


def difference_table(name: str, what: str, world: str, comparison: Comparison) -> Table:
    """Methods as rows, the world's key metrics' paired differences (mean [95 % CI]) and the
    number of pairs as columns; ``what`` names the difference (e.g. "squared - unsquared")."""
    metrics = key_metrics(world)
    rows = tuple((method_label(method), *[Interval.of(summaries[metric], metric_scale(metric)) for metric in metrics],
                  summaries[metrics[0]]["n"]) for method, summaries in comparison.items())
    caption = (f"Paired difference {what}, {world} world (same seed and episode): mean and 95 % confidence interval "
               "(rates, in percentage points: Newcombe's hybrid score interval for paired proportions; other "
               "metrics: Student t on the differences; n/a: fewer than 2 pairs); n pairs. An interval that "
               "contains 0 is no evidence of a difference.")
    headers = tuple(header for header, _ in study_world(world).key_metrics)
    return Table(name, caption, ("method", *headers, "pairs"), rows)


def difference_lines(what: str, comparisons: Mapping[str, Comparison]) -> list[str]:
    """The printed summary: per world and method, the headline metric's paired difference."""
    lines = [f"{what} (mean [95 % CI], paired by seed and episode):"]
    for world, methods in comparisons.items():
        metric = key_metrics(world)[0]
        for method, summaries in methods.items():
            d = summaries[metric]
            if d["mean"] is None:
                text = "n/a"
            elif d["ci95_low"] is None:
                text = f"{d['mean']:+.3f} [CI undefined]"
            else:
                text = f"{d['mean']:+.3f} [{d['ci95_low']:+.3f}, {d['ci95_high']:+.3f}] ({d['interval']})"
            lines.append(f"  {world:<8} {method:<5} {metric}: {text} over {d['n']} pairs")
    return lines
