"""Robustness to infeasible initial states (the paper's Sec. V-B, Q2; docs/design.md §6):
``python -m studies.infeasible_start``.

Every backend drives closed loop from the same infeasible starts: the car spawned towards or on
the opposite lane (lateral offsets up to its centre, with heading offsets), the robot spawned
inside an obstacle's safety margin. Reported per method: the first step's solver status,
the recovery rate (every footprint circle back inside the corridor / margin, and staying there),
the time to recover, maximum and integrated violation, collisions and route completion.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

from reports import (BarChart, FamilyLines, Path2D, RateGrid, RatePanel, Report, Table, TrajectoryFigure,
                     TrajectoryPanel, method_label, method_sort_key)

from .closed_loop import episode_tasks
from .framework.collect import (START_METRICS, error_lines, failure_table, group, metric_bars, metric_table,
                                violation_series, worlds_section)
from .framework.episodes import EpisodeResult, Scenario, environment, scenario_label
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .worlds import STUDY_WORLDS, study_world

STUDY = "infeasible_start"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 3}


def scenarios(profile: str) -> list[Scenario]:
    """The infeasible starts of a profile, every world's (the same for every method)."""
    return [scenario for suite in STUDY_WORLDS.values() for scenario in suite.infeasible_starts(profile)]


def run(run: StudyRun) -> list[str]:
    options = run.options
    starts = options.in_worlds(scenarios(options.profile))
    methods, trained_methods = options.methods, options.trained_methods
    tasks, trained = episode_tasks(run, starts, methods, trained_methods, with_expert=False)
    results = run.episodes(tasks)
    grouped = group(results)
    section = worlds_section(grouped, before=START_METRICS)
    setups = [setup for setup, _ in trained]
    config = {"scenarios": starts, "methods": methods, "trained": trained_methods,
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}": m.record() for s, m in trained},
              # Each world's and method's training configuration (the first seed's: only the seed differs).
              "training": {f"{s.dataset.world}/{s.training.method}": s.training for s in setups
                           if s.training.seed == options.seeds[0]},
              # The DAgger stage of each world and method that has one (the evaluated model is its).
              "dagger": {f"{s.dataset.world}/{s.training.method}": s.dagger for s in setups
                         if s.dagger is not None and s.training.seed == options.seeds[0]},
              "recovery": "violation <= 1e-3 m from then on, held >= 1 s (or to the goal)"}
    result = document(run, section, config)
    report = Report("Robustness to infeasible initial states", title_facts(result))
    for world in section:
        report.add_table(_table(world, section[world]))
        report.add_table(failure_table(world, section[world], STUDY))
    for world in section:
        report.add_figure(f"robustness_{world}", _robustness_figure(world, grouped[world], starts),
                          _robustness_caption(world))
    report.add_figure("recovery_rate", BarChart(
        [(world, metric_bars(section[world], "recovered", 100.0)) for world in section], "recovery rate [%]",
        ylim=(0, 105)),
        "Recovery rate per method (mean over starts and seeds; error bars: 95 % Wilson interval, none "
        "where fewer than 2 starts leave it undefined). A start has recovered "
        "when every footprint circle is back inside the corridor (driving) or outside every safety margin "
        "(robot) and stays there for at least 1 s, or until the goal.")
    report.add_figure("violation_over_time", FamilyLines(
        [(world, violation_series(grouped[world])) for world in section], "time [s]", "violation [m]"),
        "Violation of the feasible set over time: the median over starts (and seeds), with the band between "
        "the first and third quartiles; one row per world, one column per method family. Driving: how far "
        "the worst footprint circle reaches over the lane boundaries; robot: depth inside the safety margin.")
    report.add_figure("success_vs_offset", RateGrid(
        [(world, _success_by_offset(world, grouped[world])) for world in section], "recovered [%]"),
        "Recovery against how far outside the feasible set the start is: per method and offset bin, the "
        "starts that recovered of those driven (cell colour: the rate).")
    write_outputs(run, result, report)
    return error_lines(section) + _summary(section)


def _table(world: str, section) -> Table:
    columns = [("first-step fail [%]", "first_step_failed", 100.0), ("infeasible [%]", "first_step_infeasible", 100.0),
               ("recovered [%]", "recovered", 100.0), ("t recover [s]", "time_to_recover_s", 1.0),
               ("max viol. [m]", "max_violation_m", 1.0), ("int. viol. [m s]", "integrated_violation_m_s", 1.0),
               ("collision [%]", "collision", 100.0)]
    columns.append(study_world(world).task_column)
    return metric_table(f"infeasible_start_{world}",
                        f"Infeasible starts, {world} world: first-step solver failures (any failed status) and "
                        "infeasible reports, recovery, violation and task metrics, mean ± std over starts "
                        "(and seeds). The hard ipopt is reported as failing where it fails; the closed loop then "
                        "brakes.", section, columns)


def _robustness_caption(world: str) -> str:
    return (f"Robustness ({world}): {study_world(world).robustness_caption}. Left: t = 0 s, with the first plan "
            "(dashed) and the footprint circles; right: when the method recovered (or at the end), with the "
            "executed path (solid) and the plan of that moment. One row per method.")


FIGURE_METHODS = ("ipopt", "ipopt-soft", "dcil")  # the paper's figure; without them, the first that ran


def _robustness_figure(world: str, by_method, starts: Sequence[Scenario]):
    """Paper-style panels for the start with the largest offset: t = 0 and after recovery."""
    scenario = study_world(world).figure_start([s for s in starts if s.world == world])
    env = environment(scenario)
    panels = []
    shown = [m for m in FIGURE_METHODS if m in by_method] or list(by_method)[:len(FIGURE_METHODS)]
    for method in shown:
        result = next(r for r in by_method[method] if r.row["episode_id"] == scenario_label(scenario))
        panels += _panels(world, env, method, result)
    return TrajectoryFigure(panels, rows=max(1, len(panels) // 2))


def _panels(world: str, env, method: str, result: EpisodeResult) -> list[TrajectoryPanel]:
    trace = result.trace
    index = trace.recovery_index if trace.recovery_index is not None else len(trace.states) - 2
    index = max(0, min(index, len(trace.states) - 1))
    moments = [(0, trace.first_plan, "t = 0 s"),
               (index, trace.recovery_plan, f"t = {index * 0.1:.1f} s" + (" (recovered)" if trace.recovery_index
                                                                           is not None else " (end)"))]
    panels, suite = [], study_world(world)
    for k, plan, title in moments:
        state = trace.states[k]
        paths = [Path2D(trace.states[:k + 1, :2], "executed", method, "-", 1.4)] if k else []
        if plan is not None:
            paths.append(Path2D(np.asarray(plan)[:, :2], "planned", method, "--", 1.0))
        centres, radius = env.world.footprint.centre_points(state), env.world.footprint.radius
        window = _window(trace.states[:k + 1, :2], plan, state, margin=suite.view_margin_m)
        scene = suite.panel_scene(env)
        panels.append(TrajectoryPanel(f"{method_label(method)}, {title}", footprints=[(centres, radius, method)],
                                      paths=paths + scene.pop("paths", []), window=window, **scene))
    return panels


def _window(executed: np.ndarray, plan, state: np.ndarray, margin: float = 6.0):
    points = [executed, state[None, :2]] + ([np.asarray(plan)[:, :2]] if plan is not None else [])
    stacked = np.vstack(points)
    low, high = stacked.min(axis=0) - margin, stacked.max(axis=0) + margin
    return float(low[0]), float(high[0]), float(low[1]), float(high[1])


OFFSET_BINS = 5  # columns of the success-vs-offset grid when the starts have more distinct offsets


def _success_by_offset(world: str, by_method) -> RatePanel:
    """Starts recovered / driven per method and offset bin: equal-width bins over the offsets
    driven, or one column per offset where there are at most :data:`OFFSET_BINS` of them."""
    suite = study_world(world)
    offset = lambda row: round(suite.start_offset(suite.scenario_of_record(row["scenario"])), 3)  # noqa: E731
    methods = sorted(by_method, key=method_sort_key)
    offsets = sorted({offset(r.row) for results in by_method.values() for r in results})
    if len(offsets) <= OFFSET_BINS:
        edges, labels = None, [f"{o:g}" for o in offsets]
    else:
        edges = np.linspace(offsets[0], offsets[-1], OFFSET_BINS + 1)
        labels = [f"{low:.2f}-{high:.2f}" for low, high in zip(edges[:-1], edges[1:])]
    successes, counts = np.zeros((len(methods), len(labels)), int), np.zeros((len(methods), len(labels)), int)
    for i, method in enumerate(methods):
        for result in by_method[method]:
            value = offset(result.row)
            j = offsets.index(value) if edges is None else min(int(np.searchsorted(edges, value, side="right")) - 1,
                                                                 OFFSET_BINS - 1)
            counts[i, j] += 1
            successes[i, j] += int(bool(result.row["recovered"]))
    return RatePanel(methods, labels, successes.tolist(), counts.tolist(), suite.start_offset_label)


def _summary(section) -> list[str]:
    lines = []
    for world, entry in section.items():
        lines.append(f"{world}: method: first-step failed / infeasible, recovered, time to recover, max violation")
        for method, data in entry["methods"].items():
            m = data["metrics"]
            fmt = lambda name, scale=1.0, unit="": ("   n/a" if m[name]["mean"] is None  # noqa: E731
                                                    else f"{m[name]['mean'] * scale:6.1f}{unit}")
            lines.append(f"  {method:<12} {fmt('first_step_failed', 100, '%')} / {fmt('first_step_infeasible', 100, '%')}"
                         f"  {fmt('recovered', 100, '%')}  {fmt('time_to_recover_s', 1, ' s')}"
                         f"  {fmt('max_violation_m', 1, ' m')}")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv, selectable_methods=True)


if __name__ == "__main__":
    sys.exit(main())
