"""From episode results to the ``worlds`` part of results.json, and the shared report pieces."""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from reports import Bar, Interval, MeanStd, Series, Table, method_label, method_sort_key

from ..worlds import STUDY_WORLDS, study_world
from .episodes import EpisodeResult
from .results import summarise_rows, summarise_seeds

START_METRICS = ("first_step_failed", "first_step_infeasible", "recovered", "time_to_recover_s", "max_violation_m",
                 "integrated_violation_m_s", "failed_steps")


def group(results: Iterable[EpisodeResult], key: str = "method") -> dict[str, dict[str, list[EpisodeResult]]]:
    """Results by world, then by ``row[key]``, in the report's method order."""
    grouped: dict[str, dict[str, list[EpisodeResult]]] = defaultdict(lambda: defaultdict(list))
    for result in results:
        grouped[result.row["world"]][result.row[key]].append(result)
    return {world: {name: grouped[world][name] for name in sorted(grouped[world], key=method_sort_key)}
            for world in STUDY_WORLDS if world in grouped}


def worlds_section(grouped: Mapping[str, Mapping[str, Sequence[EpisodeResult]]], before: Sequence[str] = (),
                   extra: Mapping[str, Sequence[str]] | None = None) -> dict[str, Any]:
    """``{world: {"methods": {method: {"metrics": summaries, "seed_metrics": ..., "episodes": rows}}}}``:
    the summaries of ``before``, the world's own metrics (its suite's) and the study's ``extra`` ones
    of that world, over the episodes (``metrics``) and with the training seed as the unit
    (``seed_metrics``, :func:`~studies.framework.results.summarise_seeds`)."""
    section: dict[str, Any] = {}
    for world, methods in grouped.items():
        metrics = (*before, *study_world(world).metrics, *(extra or {}).get(world, ()))
        section[world] = {"methods": {}}
        for method, results in methods.items():
            rows = [r.row for r in results]
            ranges = study_world(world).value_ranges
            section[world]["methods"][method] = {"metrics": summarise_rows(rows, metrics, ranges),
                                                 "seed_metrics": summarise_seeds(rows, metrics, ranges),
                                                 "failures": failure_counts(rows), "episodes": rows}
    return section


def failure_counts(rows: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """How many episodes ended in each circumstance (``sims.diagnosis``), most frequent first."""
    counts: dict[str, int] = defaultdict(int)
    for row in rows:
        counts[str(row.get("failure", row.get("outcome", "unknown")))] += 1
    return dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))


def failure_table(world: str, section: Mapping[str, Any], study: str) -> Table:
    """Methods as rows, episode counts per circumstance as columns (the closed-loop diagnosis)."""
    methods = section["methods"]
    labels = sorted({label for entry in methods.values() for label in entry["failures"]},
                    key=lambda label: (label != "goal", label))
    rows = tuple((method_label(method), *[entry["failures"].get(label, 0) for label in labels]) for method, entry in methods.items())
    caption = (f"How the episodes ended, {world} world: episode counts per circumstance, over all seeds "
               "(goal; otherwise where and how the episode failed, see sims/diagnosis.py).")
    return Table(f"{study}_failures_{world}", caption, ("method", *[label.replace("_", " ") for label in labels]), rows)


def seed_table(world: str, section: Mapping[str, Any], study: str) -> Table | None:
    """The methods trained at 2 or more seeds as rows, the world's summary metrics with the seed as
    the unit as columns (mean over the seeds' means and its 95 % interval); None if no method has
    2 seeds (one seed says nothing about training noise)."""
    columns = study_world(world).summary_columns
    rows = []
    for method, entry in section["methods"].items():
        summaries = entry.get("seed_metrics", {})
        seeds = max((summary["n"] for summary in summaries.values()), default=0)
        if seeds >= 2:
            rows.append((method_label(method), seeds,
                         *[Interval.of(summaries.get(metric), scale, signed=False) for _, metric, scale in columns]))
    if not rows:
        return None
    caption = (f"Between training seeds, {world} world: each seed's mean over its episodes, then the mean of those "
               "and its 95 % Student-t interval over the seeds (in the metric's range). The episodes of one model "
               "fail together, so this, not the interval over all episodes, is a configuration's uncertainty.")
    return Table(f"{study}_seeds_{world}", caption, ("method", "seeds", *[_header(label, scale) for label, _, scale in columns]),
                 tuple(rows))


def _header(label: str, scale: float) -> str:
    """A summary column's header: a rate shown in % (scale 100) says so."""
    return f"{label} [%]" if scale == 100.0 else label


def short_table(world: str, section: Mapping[str, Any], study: str) -> Table:
    """Methods as rows, the world's first two summary metrics (its headline rate and its partner)
    with their 95 % intervals over the episodes of every seed pooled, beside the paper's values
    (:attr:`~studies.worlds.base.StudyWorld.paper_values`; "–" where the paper has no such row, and
    no paper column in a world the paper has not). The interval between training seeds, wider
    where the seeds differ, is :func:`seed_table`'s."""
    suite = study_world(world)
    columns = suite.summary_columns[:2]
    headers = [_header(label, scale) for label, _, scale in columns]
    rows = []
    for method, entry in section["methods"].items():
        row = (method_label(method), *[Interval.of(entry["metrics"].get(metric), scale, signed=False)
                                       for _, metric, scale in columns])
        if suite.paper_values:
            paper = suite.paper_values.get(method)
            row += ("–" if paper is None else " / ".join(f"{value:g}" for value in paper),)
        rows.append(row)
    caption = (f"In short, {world} world: {headers[0]} and {headers[1]}, mean and 95 % interval over the episodes of "
               "every seed pooled (Wilson for a rate, Student t for a score; between the seeds, see the seed table)"
               + (", and the paper's values." if suite.paper_values else "."))
    paper_column = (f"paper {' / '.join(headers)}",) if suite.paper_values else ()
    return Table(f"{study}_short_{world}", caption, ("method", *headers, *paper_column), tuple(rows), digits=1)


def metric_table(name: str, caption: str, section: Mapping[str, Any],
                 columns: Sequence[tuple[str, str, float]]) -> Table:
    """Methods as rows; ``columns`` are ``(header, metric, scale)`` (scale 100 turns a rate into %)."""
    methods = section["methods"]
    rows = []
    for method, entry in methods.items():
        rows.append((method_label(method), *[MeanStd.of(entry["metrics"].get(metric), scale)
                                             for _, metric, scale in columns]))
    return Table(name, caption, ("method", *[header for header, _, _ in columns]), tuple(rows))


def metric_bars(section: Mapping[str, Any], metric: str, scale: float = 1.0,
                error: str = "ci95") -> list[Bar]:
    """One bar per method: the mean, with its 95 % interval (or the std) as error bar; none
    where that is undefined. A rate's Wilson interval is not symmetric about the mean, so the
    bar keeps both of its ends."""
    bars = []
    for method, entry in section["methods"].items():
        summary = entry["metrics"].get(metric) or {}
        mean = summary.get("mean")
        if mean is None:
            bars.append(Bar(method, float("nan")))
            continue
        low, high, std = summary.get("ci95_low"), summary.get("ci95_high"), summary.get("std")
        if error == "ci95":
            lengths = (float("nan"),) * 2 if low is None or high is None else (mean - low, high - mean)
        else:
            lengths = (float("nan") if std is None else std,) * 2
        bars.append(Bar(method, mean * scale, (lengths[0] * scale, lengths[1] * scale)))
    return bars


def violation_series(results_by_method: Mapping[str, Sequence[EpisodeResult]]) -> list[Series]:
    """Per method, the median violation over time across its episodes (shorter ones padded with
    their last value), with the interquartile band: the quartiles say how a typical start fares,
    where a min-max band would be set by the one worst start."""
    series = []
    for method, results in results_by_method.items():
        traces = [r.trace.violation_m for r in results if len(r.trace.violation_m)]
        if not traces:
            continue
        length = max(len(t) for t in traces)
        padded = np.array([np.pad(t, (0, length - len(t)), mode="edge") for t in traces])
        x = np.arange(length) * _dt(results[0])
        low, median, high = np.percentile(padded, [25.0, 50.0, 75.0], axis=0)
        series.append(Series(method, x, median, band=(low, high)))
    return series


def _dt(result: EpisodeResult) -> float:
    time_s = result.trace.time_s
    return float(time_s[1] - time_s[0]) if len(time_s) > 1 else 0.1


def error_lines(section: Mapping[str, Any]) -> list[str]:
    """One summary line per method whose planner raised in some episode (counted, not hidden)."""
    lines = []
    for world, entry in section.items():
        for method, data in entry["methods"].items():
            errors = [row for row in data["episodes"] if row.get("planner_error")]
            if errors:
                lines.append(f"  WARNING {world} {method}: {len(errors)} of {len(data['episodes'])} episodes ended "
                             f"with a planner error, e.g. {errors[0].get('error', '?')}")
    return lines
