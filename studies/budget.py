"""Quality against compute: every method at several levels of its budget knob, driven on the same
unseen scenarios (docs/design.md §6): ``python -m studies.budget``.

Each method's knob (studies/framework/budgets.py): the iteration cap of IPOPT, FATROP, the QP layer
and the hybrids' solver after DCIL, and the correction steps of DCIL and DKM≤; IL, SL and DKM have
none and are one point each. Every level drives the closed-loop scenarios of the closed-loop study
(robot episodes, driving routes of the test town) on the zoo's models. Per level: the world's two
quality metrics (robot GRR and CR, driving score and success) with 95 % intervals (Wilson for rates,
Student t for the score), the p50 and p95 of the planner's wall time per step, pooled over the
level's episodes as they ran, and the steps where the failure policy or the planner's own fallback
acted. The report: per world, quality against the p50 step time with the Pareto front; a table of
every level; which method is ahead at 1, 5 and 20 ms; and each hybrid level against the best a
direct solver reaches in no more time, paired on the same episodes.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np

from dcil_opt.methods import Family, method_spec
from reports import Interval, Report, Table, TradeoffLine, TradeoffPanel, TradeoffPlot, method_label, method_sort_key

from .closed_loop import closed_loop_scenarios, episode_tasks
from .framework.budgets import budget_knob
from .framework.collect import error_lines, worlds_section
from .framework.episodes import EpisodeResult, EpisodeTask
from .framework.pairing import keyed_rows, paired_metrics
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .worlds import study_world

STUDY = "budget"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 3}
TIME_BUDGETS_MS = (1.0, 5.0, 20.0)  # the step times the study answers "which method is ahead" at


def level_key(method: str, budget: int | None) -> str:
    """A level's name in results.json: ``METHOD@LEVEL``, or the method alone without a knob."""
    return method if budget is None else f"{method}@{budget}"


def budget_tasks(tasks: Sequence[EpisodeTask], profile: str) -> list[EpisodeTask]:
    """Every task once per level of its method's knob (once, as it is, for a method without one)."""
    expanded = []
    for task in tasks:
        knob = budget_knob(task.method)
        expanded += [task] if knob is None else [replace(task, budget=level) for level in knob.levels_of(profile)]
    return expanded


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


def level_summary(method: str, budget: int | None, results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """A level's knob, its pooled per-step planner times and its fallbacks."""
    knob = budget_knob(method)
    times = np.concatenate([r.trace.solve_ms for r in results]) if results else np.zeros(0)
    steps = sum(int(r.row["steps"]) for r in results)
    fallbacks = sum(int(r.row["failed_steps"]) for r in results)
    iterations = [r.row["max_iterations"] for r in results if r.row.get("max_iterations") is not None]
    return {"method": method, "knob": None if knob is None else knob.name, "unit": None if knob is None else knob.unit,
            "level": budget, "episodes": len(results), "steps": steps,
            "step_ms_p50": float(np.percentile(times, 50)) if times.size else None,
            "step_ms_p95": float(np.percentile(times, 95)) if times.size else None,
            "fallback_steps": fallbacks, "fallback_percent": 100.0 * fallbacks / steps if steps else None,
            "max_iterations": max(iterations, default=None)}


def run(run: StudyRun) -> list[str]:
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
            method, budget = _split(key)
            section[world]["methods"][key]["budget"] = level_summary(method, budget, level_results)
        _mark_fronts(world, section[world]["methods"])
    at_time = {world: ahead_at(world, section[world]["methods"]) for world in section}
    warm_start = {world: warm_start_against_direct(world, section[world]["methods"]) for world in section}
    knobs = {method: {"name": knob.name, "unit": knob.unit, "levels": list(knob.levels_of(profile))}
             for method in methods if (knob := budget_knob(method)) is not None}
    config = {"scenarios": starts, "methods": methods, "knobs": knobs, "time_budgets_ms": TIME_BUDGETS_MS,
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}": m.record() for s, m in trained}}
    result = document(run, section, config, {"ahead_at_time": at_time, "warm_start_against_direct": warm_start})
    report = Report("Quality against compute", title_facts(result))
    for world in section:
        report.add_figure(f"budget_{world}", tradeoff_figure(world, section[world]["methods"]),
                          f"Quality against compute, {world} world: each method through the levels of its budget knob "
                          "(one point without a knob), against the p50 of the planner's wall time per step in the "
                          "episodes (log scale); error bars: 95 % intervals (Wilson for rates, Student t for the "
                          "score) over the episodes. Ringed and joined in grey: the Pareto front, each point labelled "
                          "with its method and level.")
    for world in section:
        report.add_table(level_table(world, section[world]["methods"]))
        report.add_table(ahead_table(world, at_time[world]))
        if warm_start[world]:
            report.add_table(warm_start_table(world, warm_start[world]))
    write_outputs(run, result, report)
    return error_lines(section) + summary_lines(at_time) + warm_start_lines(warm_start)


def _split(key: str) -> tuple[str, int | None]:
    method, _, level = key.partition("@")
    return method, int(level) if level else None


def _level_order(key: str) -> tuple[tuple[int, str], int]:
    method, budget = _split(key)
    return method_sort_key(method), -1 if budget is None else budget


def _level_label(key: str, unit: bool = True) -> str:
    """``IPOPT 5 iterations``, ``DCIL 2 steps`` (without ``unit``: ``IPOPT 5``); the method's label
    alone without a knob."""
    method, budget = _split(key)
    if budget is None:
        return method_label(method)
    return f"{method_label(method)} {budget}" + (f" {budget_knob(method).unit}" if unit else "")


def _quality(world: str, entry: Mapping[str, Any], index: int = 0) -> float:
    """A level's quality metric ``index`` (its headline by default), scaled; NaN if undefined."""
    _, metric, scale, _ = study_world(world).budget_quality[index]
    mean = (entry["metrics"].get(metric) or {}).get("mean")
    return float("nan") if mean is None else mean * scale


def _p50(entry: Mapping[str, Any]) -> float:
    value = entry["budget"]["step_ms_p50"]
    return float("nan") if value is None else value


def _mark_fronts(world: str, levels: Mapping[str, Any]) -> None:
    """Each level's ``budget["pareto"]``: the quality metrics whose Pareto front it is on."""
    keys = list(levels)
    for entry in levels.values():
        entry["budget"]["pareto"] = []
    for index, (_, metric, _, higher) in enumerate(study_world(world).budget_quality):
        points = [(_p50(levels[k]), _quality(world, levels[k], index)) for k in keys]
        for i in pareto_front(points, higher):
            levels[keys[i]]["budget"]["pareto"].append(metric)


def ahead_at(world: str, levels: Mapping[str, Any]) -> dict[str, Any]:
    """Per time budget T: the level of best headline quality among those with a p50 step time of
    at most T, the best level of any other method, and their paired difference over the episodes."""
    _, metric, scale, higher = study_world(world).budget_quality[0]
    sign = 1.0 if higher else -1.0
    answers: dict[str, Any] = {}
    for limit in TIME_BUDGETS_MS:
        within = [k for k, e in levels.items() if _p50(e) <= limit and np.isfinite(_quality(world, e))]
        ranked = sorted(within, key=lambda k: (-sign * _quality(world, levels[k]), _p50(levels[k])))
        if not ranked:
            answers[f"{limit:g}"] = None
            continue
        best = ranked[0]
        runner_up = next((k for k in ranked if _split(k)[0] != _split(best)[0]), None)
        difference = None
        if runner_up is not None:
            difference = paired_metrics(keyed_rows(levels[best]["episodes"]), keyed_rows(levels[runner_up]["episodes"]),
                                        [metric])[metric]
        answers[f"{limit:g}"] = {"best": best, "runner_up": runner_up, "metric": metric, "scale": scale,
                                 "best_minus_runner_up": difference}
    return answers


def warm_start_against_direct(world: str, levels: Mapping[str, Any]) -> dict[str, Any]:
    """Each hybrid level against the best direct-solver level whose p50 step time is at most the
    hybrid's (the same time spent on solver iterations from the solver's own start), paired on
    the episodes: hybrid - direct in the headline quality."""
    _, metric, _, higher = study_world(world).budget_quality[0]
    sign = 1.0 if higher else -1.0
    direct = [k for k, e in levels.items() if method_spec(_split(k)[0]).family is Family.DIRECT
              and np.isfinite(_quality(world, e))]
    comparisons: dict[str, Any] = {}
    for key, entry in levels.items():
        if method_spec(_split(key)[0]).family is not Family.HYBRID or not np.isfinite(_p50(entry)):
            continue
        affordable = [k for k in direct if _p50(levels[k]) <= _p50(entry)]
        rival = max(affordable, key=lambda k: sign * _quality(world, levels[k]), default=None)
        difference = None if rival is None else paired_metrics(
            keyed_rows(entry["episodes"]), keyed_rows(levels[rival]["episodes"]), [metric])[metric]
        comparisons[key] = {"direct": rival, "metric": metric, "hybrid_minus_direct": difference}
    return comparisons


def tradeoff_figure(world: str, levels: Mapping[str, Any]) -> TradeoffPlot:
    by_method: dict[str, list[str]] = defaultdict(list)
    for key in levels:
        by_method[_split(key)[0]].append(key)
    panels = []
    for index, (label, metric, scale, _) in enumerate(study_world(world).budget_quality):
        lines = []
        for method, keys in by_method.items():
            summaries = [levels[k]["metrics"].get(metric) or {} for k in keys]
            lines.append(TradeoffLine(method, np.array([_p50(levels[k]) for k in keys]),
                                      np.array([_quality(world, levels[k], index) for k in keys]),
                                      np.array([_scaled(s.get("ci95_low"), scale) for s in summaries]),
                                      np.array([_scaled(s.get("ci95_high"), scale) for s in summaries])))
        front = sorted((_p50(levels[k]), _quality(world, levels[k], index), _level_label(k, unit=False))
                       for k in levels if metric in levels[k]["budget"]["pareto"])
        panels.append(TradeoffPanel(f"{world}: {label.split(' [')[0]}", label, lines, tuple(front)))
    return TradeoffPlot(panels, "p50 planner time per step [ms]", ylim=(-3.0, 103.0))


def _scaled(value: float | None, scale: float) -> float:
    return float("nan") if value is None else value * scale


def level_table(world: str, levels: Mapping[str, Any]) -> Table:
    quality = study_world(world).budget_quality
    rows = []
    for key, entry in levels.items():
        budget = entry["budget"]
        rows.append((method_label(budget["method"]), budget["knob"] or "none",
                     "-" if budget["level"] is None else budget["level"],
                     *[Interval.of(entry["metrics"].get(metric), scale) for _, metric, scale, _ in quality],
                     _optional(budget["step_ms_p50"]), _optional(budget["step_ms_p95"]),
                     _optional(budget["fallback_percent"]), budget["max_iterations"],
                     "yes" if budget["pareto"] else ""))
    caption = (f"Every budget level, {world} world: quality with its 95 % interval over the episodes, the p50 and p95 "
               "of the planner's wall time per step pooled over the episodes, the steps where the failure policy or "
               "the planner's fallback acted, the most iterations (or correction steps) of one step (0 for the QP "
               "layer: DAQP, its backend in the studies, does not report them) and whether the level is on a Pareto "
               "front.")
    return Table(f"budget_{world}", caption, ("method", "knob", "level", *[label for label, *_ in quality],
                                              "p50 [ms]", "p95 [ms]", "fallback [% steps]", "max iter", "Pareto"),
                 tuple(rows))


def _optional(value: float | None) -> float | str:
    return "n/a" if value is None else value


def ahead_table(world: str, answers: Mapping[str, Any]) -> Table:
    rows = []
    for limit, answer in answers.items():
        if answer is None:
            rows.append((f"{limit} ms", "none within", "", "", ""))
            continue
        difference, scale = answer["best_minus_runner_up"], answer["scale"]
        rows.append((f"{limit} ms", _level_label(answer["best"]),
                     "" if answer["runner_up"] is None else _level_label(answer["runner_up"]),
                     Interval.of(difference, scale) if difference else "", _verdict(difference)))
    header = study_world(world).budget_quality[0][0]
    caption = (f"Which method is ahead at a step-time budget, {world} world: of the levels whose p50 step time is at "
               f"most the budget, the best in {header}, the best level of any other method, and their paired "
               "difference over the same episodes with its 95 % interval (Newcombe's for rates, Student t "
               "otherwise); ahead where the interval excludes 0.")
    return Table(f"budget_{world}_ahead", caption, ("budget", "best", "runner-up", f"difference {header}", "verdict"),
                 tuple(rows))


def warm_start_table(world: str, comparisons: Mapping[str, Any]) -> Table:
    header = study_world(world).budget_quality[0][0]
    rows = tuple((_level_label(key), "none as fast" if c["direct"] is None else _level_label(c["direct"]),
                  Interval.of(c["hybrid_minus_direct"], _scale(world)) if c["hybrid_minus_direct"] else "",
                  _verdict(c["hybrid_minus_direct"])) for key, c in comparisons.items())
    caption = (f"A learned warm start against more solver iterations, {world} world: each hybrid level against the "
               f"direct-solver level best in {header} among those whose p50 step time is at most the hybrid's, "
               "hybrid - direct paired over the same episodes with its 95 % interval.")
    return Table(f"budget_{world}_warm_start", caption, ("hybrid level", "direct level", f"difference {header}",
                                                           "verdict"), rows)


def _scale(world: str) -> float:
    return study_world(world).budget_quality[0][2]


def _verdict(difference: Mapping[str, Any] | None) -> str:
    if not difference or difference.get("ci95_low") is None:
        return "undecided"
    if difference["ci95_low"] > 0:
        return "ahead"
    if difference["ci95_high"] < 0:
        return "behind"
    return "tied"


def summary_lines(at_time: Mapping[str, Mapping[str, Any]]) -> list[str]:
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
