"""Paired differences between two arms of a study, episode by episode: the loss ablation's
squared - unsquared norm, the closed loop's reference method - every other trained planner, and
``studies.tools.compare``'s treatment - control.

Two arms are paired by (training seed, episode): both ran the same start with models of the same
seed, so the pair's difference removes what the episode and the seed's data contribute to both.
Over the pairs, rates get Newcombe's paired interval and other metrics the Student-t interval on
the differences (:func:`studies.framework.results.paired_difference`). Over the seeds, each seed's
difference of the two arms' means gets the Student-t interval: the episodes of one model succeed
or fail together, so this is the honest width of one configuration against another. A relative
change (the treatment's mean in percent of the control's, less 100) is summarised both ways too
(:func:`arm_comparison`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from reports import Interval, Table, method_label

from ..worlds import study_world
from .results import Summary, ValueRange, paired_difference, paired_relative_change, summarise

RATE_METRICS = ("goal_reached", "collision", "success")  # booleans: reported in percentage points
Keyed = Mapping[tuple[int, str], Mapping[str, Any]]  # (training seed, episode id) -> result row
Comparison = Mapping[str, Mapping[str, Summary]]  # method -> metric -> paired summary


def keyed_rows(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[int, str], Mapping[str, Any]]:
    """Result rows by (training seed, episode id), what two arms are paired on."""
    return {(int(row["seed"]), str(row["episode_id"])): row for row in rows}


def paired_metrics(treatment: Keyed, control: Keyed, metrics: Sequence[str]) -> dict[str, Summary]:
    """``treatment - control`` of each metric over the pairs both arms ran (a key only one arm has
    is left out). The rows' values go in as they are, so a rate's booleans get the paired
    interval for proportions."""
    keys = sorted(treatment.keys() & control.keys())
    return {metric: paired_difference([treatment[k].get(metric) for k in keys], [control[k].get(metric) for k in keys])
            for metric in metrics}


def seed_differences(treatment: Keyed, control: Keyed, metric: str,
                     value_range: ValueRange | None = None) -> tuple[list[float], Summary]:
    """Per training seed, the treatment's mean of ``metric`` less the control's over that seed's
    pairs; and their Student-t summary over the seeds, intersected with the range a difference of
    two means in ``value_range`` can take (a rate's: [-1, 1])."""
    lowest, highest = value_range or (-math.inf, math.inf)
    return _over_seeds(treatment, control, metric, lambda ours, theirs: ours - theirs,
                       (lowest - highest, highest - lowest))


def seed_relative_changes(treatment: Keyed, control: Keyed, metric: str,
                          value_range: ValueRange | None = None) -> tuple[list[float], Summary]:
    """Per training seed, ``100 (treatment's mean / control's mean - 1)`` of ``metric`` over that
    seed's pairs [%] (NaN where the control's mean is 0); and their Student-t summary over the
    seeds, kept above -100 % where ``value_range`` says the metric is never negative."""
    floor = -100.0 if value_range is not None and value_range[0] >= 0.0 else -math.inf
    return _over_seeds(treatment, control, metric,
                       lambda ours, theirs: 100.0 * (ours / theirs - 1.0) if theirs != 0 else math.nan,
                       (floor, math.inf))


def _over_seeds(treatment: Keyed, control: Keyed, metric: str, statistic: Callable[[float, float], float],
                value_range: ValueRange) -> tuple[list[float], Summary]:
    """``statistic(treatment's mean, control's mean)`` per training seed over that seed's pairs,
    and its Student-t summary over the seeds within ``value_range``."""
    keys = sorted(treatment.keys() & control.keys())
    per_seed = []
    for seed in sorted({seed for seed, _ in keys}):
        ours = [_number(treatment[k].get(metric)) for k in keys if k[0] == seed]
        theirs = [_number(control[k].get(metric)) for k in keys if k[0] == seed]
        # A seed without values on one side gives NaN, which the summary leaves out.
        per_seed.append(float(statistic(np.nanmean(ours), np.nanmean(theirs))) if _any(ours) and _any(theirs)
                        else math.nan)
    return per_seed, summarise(per_seed, "continuous", value_range=value_range)


def arm_comparison(treatment: Keyed, control: Keyed, world: str) -> dict[str, dict[str, Any]]:
    """``treatment - control`` on each of the world's key metrics: over the (seed, episode) pairs,
    per seed and over the seeds; and the relative change ``100 (treatment / control - 1)`` [%] of
    the means, over the pairs (delta method) and over the seeds (Student t on each seed's change)."""
    metrics = key_metrics(world)
    seeds = {metric: seed_differences(treatment, control, metric, metric_range(world, metric)) for metric in metrics}
    relative = {metric: seed_relative_changes(treatment, control, metric, metric_range(world, metric))
                for metric in metrics}
    keys = sorted(treatment.keys() & control.keys())
    return {"over_pairs": paired_metrics(treatment, control, metrics),
            "per_seed": {metric: per_seed for metric, (per_seed, _) in seeds.items()},
            "over_seeds": {metric: summary for metric, (_, summary) in seeds.items()},
            "relative_over_pairs": {metric: paired_relative_change([treatment[k].get(metric) for k in keys],
                                                                   [control[k].get(metric) for k in keys])
                                    for metric in metrics},
            "relative_per_seed": {metric: per_seed for metric, (per_seed, _) in relative.items()},
            "relative_over_seeds": {metric: summary for metric, (_, summary) in relative.items()}}


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _any(values: Sequence[float]) -> bool:
    return any(not math.isnan(v) for v in values)


def key_metrics(world: str) -> tuple[str, ...]:
    """The metrics a world's paired differences are taken on, its headline first (the world's suite's)."""
    return tuple(metric for _, metric in study_world(world).key_metrics)


def metric_scale(metric: str) -> float:
    return 100.0 if metric in RATE_METRICS else 1.0


def metric_range(world: str, metric: str) -> ValueRange | None:
    """The values one episode's ``metric`` can take: [0, 1] for a rate, else the world's range."""
    return (0.0, 1.0) if metric in RATE_METRICS else study_world(world).value_ranges.get(metric)


def difference_table(name: str, what: str, world: str, comparison: Comparison,
                     over_seeds: Comparison | None = None, relative: Comparison | None = None,
                     relative_over_seeds: Comparison | None = None) -> Table:
    """Methods as rows, the world's key metrics' paired differences (mean [95 % CI]) and the
    number of pairs as columns; ``what`` names the difference (e.g. "squared - unsquared"). With
    ``over_seeds`` (method -> metric -> summary over the seeds), the differences over the seeds of
    the headline metric and of the world's rate follow as the last columns; with ``relative`` (and
    ``relative_over_seeds``), the headline metric's relative change [%] over the pairs (and over
    the seeds) after them."""
    suite = study_world(world)
    metrics = key_metrics(world)
    headline = metrics[0]
    header_of = {metric: header for header, metric in suite.key_metrics}
    headline_name = header_of[headline].split(" [")[0]  # without its unit
    seed_metrics = tuple(dict.fromkeys((headline, suite.rate))) if over_seeds is not None else ()
    relative_parts = [part for part in (relative, relative_over_seeds) if part is not None]
    rows = []
    for method, summaries in comparison.items():
        rows.append((method_label(method),
                     *[Interval.of(summaries[metric], metric_scale(metric)) for metric in metrics],
                     summaries[headline]["n"],
                     *[Interval.of(over_seeds[method][metric], metric_scale(metric)) for metric in seed_metrics],
                     *[Interval.of(part[method][headline], 1.0) for part in relative_parts]))
    caption = (f"Paired difference {what}, {world} world (same seed and episode): mean and 95 % confidence interval "
               "(rates, in percentage points: Newcombe's hybrid score interval for paired proportions; other "
               "metrics: Student t on the differences; n/a: fewer than 2 pairs); n pairs.")
    if seed_metrics:
        caption += (" \"over seeds\": over the training seeds (each seed's difference of the means, Student t over "
                    "the seeds; n/a below 2 seeds), the uncertainty of one configuration against the other.")
    if relative_parts:
        caption += (f" \"relative\": the change of the mean {headline_name} in percent of the control's, "
                    "over the pairs (delta method for a ratio of paired means)"
                    + (" and over the seeds (each seed's change, Student t)" if relative_over_seeds is not None else "")
                    + "; n/a where the control's mean is 0.")
    caption += " An interval that contains 0 is no evidence of a difference."
    relative_headers = [f"{headline_name} relative [%]" + suffix
                        for part, suffix in ((relative, ""), (relative_over_seeds, " over seeds")) if part is not None]
    headers = (*[header_of[metric] for metric in metrics], "pairs",
               *[f"{header_of.get(metric, metric)} over seeds" for metric in seed_metrics], *relative_headers)
    return Table(name, caption, ("method", *headers), tuple(rows))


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
