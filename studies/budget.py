"""Quality against compute: every method at several levels of its budget knob, driven on the same
unseen scenarios (docs/design.md §6): ``python -m studies.budget``.

Each method's knob (studies/framework/budgets.py): the iteration cap of IPOPT, FATROP, the QP layer
and the hybrids' solver after DCIL, and the correction steps of DCIL and DKM≤; IL, SL and DKM have
none and are one point each. Every level drives the closed-loop study's scenarios (robot episodes,
driving routes of the test town) on the zoo's models. Per level: the world's two quality metrics
(robot GRR and CR, driving score and success) with 95 % intervals (Wilson for rates, Student t for
the score), the p50 and p95 of the planner's wall time per step, pooled over the level's episodes
as they ran, and the steps where the failure policy or the planner's own fallback acted. The
report: per world, quality against the p50 step time with the Pareto front; a table of every
level; which method is ahead at 1, 5 and 20 ms; and each hybrid level against the best a direct
solver reaches in no more time, paired on the same episodes (studies/framework/tradeoffs.py).
"""

from __future__ import annotations

import sys
from collections import defaultdict
from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np

from reports import Interval, Report, Table, TradeoffLine, TradeoffPanel, TradeoffPlot, method_label, method_sort_key

from .closed_loop import closed_loop_scenarios, episode_tasks
from .framework.budgets import budget_knob
from .framework.collect import error_lines, worlds_section
from .framework.episodes import EpisodeResult, EpisodeTask
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .framework.tradeoffs import (ahead_at, level_key, level_summary, mark_pareto_fronts, quality, split_level_key,
                                  step_ms_p50, warm_start_against_direct)
from .worlds import study_world

STUDY = "budget"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 3}
TIME_BUDGETS_MS = (1.0, 5.0, 20.0)  # the step times the study answers "which method is ahead" at


def budget_tasks(tasks: Sequence[EpisodeTask], profile: str) -> list[EpisodeTask]:
    """Every task once per level of its method's knob (once, as it is, for a method without one),
    level by level: a worker then builds each level's solver once, not once per episode (a
    process keeps only the last few compiled solvers)."""
    expanded = []
    for task in tasks:
        knob = budget_knob(task.method)
        expanded += [task] if knob is None else [replace(task, budget=level) for level in knob.levels_of(profile)]
    order = {task.scenario: i for i, task in enumerate(tasks)}
    return sorted(expanded, key=lambda t: (method_sort_key(t.method), -1 if t.budget is None else t.budget, t.seed,
                                           order[t.scenario]))


def run(run: StudyRun) -> list[str]:
    """Drive every level of every method, then summarise, compare and report them."""
    profile = run.options.profile
    starts = run.options.in_worlds(closed_loop_scenarios(profile))
    methods = run.options.methods
    base, trained = episode_tasks(run, starts, methods, run.options.trained_methods, with_expert=False)
    results = run.episodes(budget_tasks(base, profile))
    grouped: dict[str, dict[str, list[EpisodeResult]]] = defaultdict(lambda: defaultdict(list))
    for result in results:
        grouped[result.row["world"]][level_key(result.row["planner"], result.row.get("budget"))].append(result)
    ordered = {world: dict(sorted(levels.items(), key=lambda item: _level_order(item[0])))
               for world, levels in grouped.items()}
    section = worlds_section(ordered)
    for world, levels in ordered.items():
        for key, level_results in levels.items():
            section[world]["methods"][key]["budget"] = level_summary(*split_level_key(key), level_results)
        mark_pareto_fronts(world, section[world]["methods"])
    at_time = {world: ahead_at(world, section[world]["methods"], TIME_BUDGETS_MS) for world in section}
    warm_start = {world: warm_start_against_direct(world, section[world]["methods"]) for world in section}
    knobs = {method: {"name": knob.name, "unit": knob.unit, "levels": list(knob.levels_of(profile))}
             for method in methods if (knob := budget_knob(method)) is not None}
    executor = ("serial" if run.options.executor == "serial"
                else f"{run.options.executor} executor, {run.executor.workers} workers")
    config = {"scenarios": starts, "methods": methods, "knobs": knobs, "time_budgets_ms": TIME_BUDGETS_MS,
              "timing": {"executor": executor},
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}": m.record() for s, m in trained}}
    # Everything derived from the measured step times sits under "timing" (results.without_timing).
    result = document(run, section, config, {"timing": {"ahead_at_time": at_time,
                                                        "warm_start_against_direct": warm_start}})
    report = Report("Quality against compute", title_facts(result))
    for world in section:
        report.add_figure(f"budget_{world}", tradeoff_figure(world, section[world]["methods"]),
                          f"Quality against compute, {world} world: each method through the levels of its budget knob "
                          "(one point without a knob), against the p50 of the planner's wall time per step in the "
                          f"episodes ({executor}; log scale); error bars: 95 % intervals (Wilson for rates, Student t "
                          "for the score) over the episodes. Ringed and joined in grey: the Pareto front, each point "
                          "labelled with its method and level.")
    for world in section:
        report.add_table(level_table(world, section[world]["methods"]))
        report.add_table(ahead_table(world, at_time[world]))
        if warm_start[world]:
            report.add_table(warm_start_table(world, warm_start[world]))
    write_outputs(run, result, report)
    return error_lines(section) + summary_lines(at_time) + warm_start_lines(warm_start)


def _level_order(key: str) -> tuple[tuple[int, str], int]:
    method, budget = split_level_key(key)
    return method_sort_key(method), -1 if budget is None else budget


def _level_label(key: str, unit: bool = True) -> str:
    """``IPOPT 5 iterations``, ``DCIL 2 steps`` (without ``unit``: ``IPOPT 5``); the method's label
    alone without a knob."""
    method, budget = split_level_key(key)
    if budget is None:
        return method_label(method)
    return f"{method_label(method)} {budget}" + (f" {budget_knob(method).unit}" if unit else "")


def tradeoff_figure(world: str, levels: Mapping[str, Any]) -> TradeoffPlot:
    """One panel per quality metric of the world: every method's line through its levels, with
    the intervals, against the p50 step time; the Pareto front ringed."""
    by_method: dict[str, list[str]] = defaultdict(list)
    for key in levels:
        by_method[split_level_key(key)[0]].append(key)
    panels = []
    for index, (label, metric, scale, _) in enumerate(study_world(world).budget_quality):
        lines = []
        for method, keys in by_method.items():
            ends = [[(levels[k]["metrics"].get(metric) or {}).get(end) for k in keys]
                    for end in ("ci95_low", "ci95_high")]
            low, high = (np.array([np.nan if v is None else v * scale for v in values]) for values in ends)
            lines.append(TradeoffLine(method, np.array([step_ms_p50(levels[k]) for k in keys]),
                                      np.array([quality(world, levels[k], index) for k in keys]), low, high))
        front = sorted((step_ms_p50(levels[k]), quality(world, levels[k], index), _level_label(k, unit=False))
                       for k in levels if metric in levels[k]["budget"]["timing"]["pareto"])
        panels.append(TradeoffPanel(f"{world}: {label.split(' [')[0]}", label, lines, tuple(front)))
    return TradeoffPlot(panels, "p50 planner time per step [ms]", ylim=(-3.0, 103.0))


def level_table(world: str, levels: Mapping[str, Any]) -> Table:
    """Every level: its knob, quality with intervals, step times, fallbacks, iterations, front."""
    quality_columns = study_world(world).budget_quality
    rows = []
    for entry in levels.values():
        budget = entry["budget"]
        timing = budget["timing"]
        rows.append((method_label(budget["method"]), budget["knob"] or "none",
                     "-" if budget["level"] is None else budget["level"],
                     *[Interval.of(entry["metrics"].get(metric), scale, signed=False) for _, metric, scale, _ in quality_columns],
                     _optional(timing["step_ms_p50"]), _optional(timing["step_ms_p95"]),
                     _optional(budget["fallback_percent"]), budget["max_iterations"],
                     "yes" if timing["pareto"] else ""))
    caption = (f"Every budget level, {world} world: quality with its 95 % interval over the episodes, the p50 and p95 "
               "of the planner's wall time per step pooled over the episodes, the steps where the failure policy or "
               "the planner's fallback acted, the most iterations (or correction steps) of one step, and whether the "
               "level is on a Pareto front. A FATROP solver on the driving lanes' candidate segments may solve up to "
               "three times in one step (the iterations summed).")
    return Table(f"budget_{world}", caption, ("method", "knob", "level", *[label for label, *_ in quality_columns],
                                              "p50 [ms]", "p95 [ms]", "fallback [% steps]", "max iter", "Pareto"),
                 tuple(rows))


def _optional(value: float | None) -> float | str:
    return "n/a" if value is None else value


def ahead_table(world: str, answers: Mapping[str, Any]) -> Table:
    """Per step-time budget: the best level, the runner-up of another method, their difference."""
    rows = []
    for limit, answer in answers.items():
        if answer is None:
            rows.append((f"{limit} ms", "none within", "", "", ""))
            continue
        difference = answer["best_minus_runner_up"]
        rows.append((f"{limit} ms", _level_label(answer["best"]),
                     "" if answer["runner_up"] is None else _level_label(answer["runner_up"]),
                     Interval.of(difference, answer["scale"]) if difference else "", _verdict(difference)))
    header = study_world(world).budget_quality[0][0]
    caption = (f"Which method is ahead at a step-time budget, {world} world: of the levels whose p50 step time is at "
               f"most the budget, the best in {header}, the best level of any other method, and their paired "
               "difference over the same episodes with its 95 % interval (Newcombe's for rates, Student t "
               "otherwise); ahead where the interval excludes 0.")
    return Table(f"budget_{world}_ahead", caption, ("budget", "best", "runner-up", f"difference {header}", "verdict"),
                 tuple(rows))


def warm_start_table(world: str, comparisons: Mapping[str, Any]) -> Table:
    """Each hybrid level against the best direct-solver level no slower than it."""
    header = study_world(world).budget_quality[0][0]
    rows = tuple((_level_label(key), "none as fast" if c["direct"] is None else _level_label(c["direct"]),
                  Interval.of(c["hybrid_minus_direct"], c["scale"]) if c["hybrid_minus_direct"] else "",
                  _verdict(c["hybrid_minus_direct"])) for key, c in comparisons.items())
    caption = (f"A learned warm start against more solver iterations, {world} world: each hybrid level against the "
               f"direct-solver level best in {header} among those whose p50 step time is at most the hybrid's, "
               "hybrid - direct paired over the same episodes with its 95 % interval.")
    return Table(f"budget_{world}_warm_start", caption, ("hybrid level", "direct level", f"difference {header}",
                                                           "verdict"), rows)


def _verdict(difference: Mapping[str, Any] | None) -> str:
    if not difference or difference.get("ci95_low") is None:
        return "undecided"
    if difference["ci95_low"] > 0:
        return "ahead"
    if difference["ci95_high"] < 0:
        return "behind"
    return "tied"


def summary_lines(at_time: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One line per world and step-time budget: the best level and its verdict against the runner-up."""
    lines = []
    for world, answers in at_time.items():
        for limit, answer in answers.items():
            if answer is None:
                lines.append(f"  {world} at {limit} ms: no level that fast")
                continue
            difference = answer["best_minus_runner_up"]
            against = "" if answer["runner_up"] is None else (
                f" vs {_level_label(answer['runner_up'])}: {_verdict(difference)}"
                + ("" if not difference or difference.get("mean") is None else
                   f" ({difference['mean'] * answer['scale']:+.1f})"))
            lines.append(f"  {world} at {limit} ms: {_level_label(answer['best'])} best{against}")
    return lines


def warm_start_lines(warm_start: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One line per world: how many hybrid levels are ahead of, tied with or behind a direct one as fast."""
    lines = []
    for world, comparisons in warm_start.items():
        verdicts: dict[str, int] = defaultdict(int)
        for comparison in comparisons.values():
            found = comparison["direct"] is not None
            verdicts[_verdict(comparison["hybrid_minus_direct"]) if found else "no direct level as fast"] += 1
        if verdicts:
            lines.append(f"  {world} hybrid levels against direct ones as fast: "
                         + ", ".join(f"{count} {verdict}" for verdict, count in sorted(verdicts.items())))
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv, selectable_methods=True)


if __name__ == "__main__":
    sys.exit(main())
