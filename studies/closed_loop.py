"""Closed-loop performance of every method in both worlds (paper Tables I and II; docs/design.md §6):
``python -m studies.closed_loop``.

Robot: goal reaching rate (GRR), collision rate (CR), time as % of the expert's (DWA) on the same
episode, kinematic constraint violations (KCV). Driving, on routes of the unseen test town:
success rate, driving score, route completion, infraction penalty and infractions per km
(layout collisions, red lights, blocked, outside lane, wrong lane), with Roach's coefficients.
Every other method that plans with trained models is paired against DCIL, the paper's method
(DCIL - method, by training seed and episode; ``comparisons`` in results.json).
"""

from __future__ import annotations

import sys
from typing import Sequence

from dcil_opt.methods import REFERENCE_METHOD
from reports import BarChart, Report, method_label

from .framework.collect import (error_lines, failure_table, group, metric_bars, seed_table, short_table,
                                worlds_section)
from .framework.episodes import MODEL_OF, EpisodeTask, Scenario
from .framework.pairing import arm_comparison, difference_lines, difference_table, keyed_rows
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .worlds import STUDY_WORLDS, study_world

STUDY = "closed_loop"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 3}


def closed_loop_scenarios(profile: str) -> list[Scenario]:
    """Normal (feasible) starts of every world: unseen robot episodes and routes of the test town."""
    return [scenario for suite in STUDY_WORLDS.values() for scenario in suite.closed_loop_scenarios(profile)]


def episode_tasks(run: StudyRun, starts: Sequence[Scenario], methods: Sequence[str], trained: Sequence[str],
                  with_expert: bool, norm: str = "") -> tuple[list[EpisodeTask], list]:
    """Train what ``methods`` need (per seed) and the episode tasks of every method and start."""
    worlds = sorted({s.world for s in starts})
    setups = [run.setup(world, method, seed, norm or "unsquared") for world in worlds for seed in run.options.seeds
              for method in trained]
    models = run.train(setups)
    paths = {(s.dataset.world, s.training.seed, m.method): str(m.path) for s, m in zip(setups, models)}
    tasks = []
    for scenario in starts:
        if with_expert:
            tasks.append(EpisodeTask(scenario, "expert", {}, run.options.seeds[0]))
        for method in methods:
            learned = method in MODEL_OF
            for seed in (run.options.seeds if learned else run.options.seeds[:1]):
                # Only the model the method plans with: a task's stored result (its content hash) must
                # not depend on which other methods the run trains, so a subset run's episodes resume.
                chosen = {MODEL_OF[method]: paths[(scenario.world, seed, MODEL_OF[method])]} if learned else {}
                tasks.append(EpisodeTask(scenario, method, chosen, seed, norm if learned else ""))
    return tasks, list(zip(setups, models))


def run(run: StudyRun) -> list[str]:
    starts = run.options.in_worlds(closed_loop_scenarios(run.options.profile))
    methods = run.options.methods
    tasks, trained = episode_tasks(run, starts, methods, run.options.trained_methods, with_expert=True)
    results = run.episodes(tasks)
    _add_time_percent(results)
    grouped = group(results)
    section = worlds_section(grouped, extra={world: tuple(study_world(world).expert_relative) for world in grouped})
    for world, entry in section.items():
        for data in entry["methods"].values():
            aggregate = study_world(world).aggregate(data["episodes"])
            if aggregate is not None:
                data["aggregate"] = aggregate
    config = {"scenarios": starts, "methods": ("expert",) + methods,
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}": m.record() for s, m in trained}}
    against = against_reference(section)
    comparisons = {f"{REFERENCE_METHOD}_minus_method": against} if against else None
    result = document(run, section, config, comparisons)
    report = Report("Closed-loop performance", title_facts(result))
    for world in section:
        report.add_table(short_table(world, section[world], STUDY))
    for world in section:
        report.add_table(study_world(world).closed_loop_table(section[world]))
    for world in section:
        table = seed_table(world, section[world], STUDY)
        if table is not None:
            report.add_table(table)
    for world, comparison in against.items():
        report.add_table(difference_table(f"{STUDY}_{world}_against_{REFERENCE_METHOD}",
                                          f"{method_label(REFERENCE_METHOD)} - method", world,
                                          {method: c["over_pairs"] for method, c in comparison.items()},
                                          {method: c["over_seeds"] for method, c in comparison.items()}))
    for world in section:
        report.add_table(failure_table(world, section[world], STUDY))
    panels = []
    for world in section:
        title, metric, scale = study_world(world).headline
        panels.append((title, metric_bars(section[world], metric, scale)))
    report.add_figure("closed_loop_scores", BarChart(panels, "[%]", ylim=(0, 105)),
                      "Closed-loop scores per method: robot goal reaching rate and driving score (mean over "
                      "episodes and seeds; error bars: 95 % CI, Wilson for the rate, Student t for the score; "
                      "none where fewer than 2 episodes leave it undefined).")
    write_outputs(run, result, report)
    summaries = [line for world in section for line in study_world(world).summary_lines(section[world])]
    differences = difference_lines(f"{REFERENCE_METHOD} - method", {
        world: {method: c["over_pairs"] for method, c in comparison.items()} for world, comparison in against.items()})
    return error_lines(section) + summaries + differences


def against_reference(section) -> dict:
    """Per world that ran the reference method (DCIL) and another method with trained models:
    reference - method for each such method and key metric, paired by (seed, episode): over the
    pairs, each seed's difference of the means, over the seeds, and as relative changes
    (:func:`~studies.framework.pairing.arm_comparison`)."""
    comparisons: dict = {}
    for world, entry in section.items():
        methods = entry["methods"]
        if REFERENCE_METHOD not in methods:
            continue
        reference = keyed_rows(methods[REFERENCE_METHOD]["episodes"])
        compared = {method: arm_comparison(reference, keyed_rows(data["episodes"]), world)
                    for method, data in methods.items() if method in MODEL_OF and method != REFERENCE_METHOD}
        if compared:
            comparisons[world] = compared
    return comparisons


def _add_time_percent(results) -> None:
    """The world's expert-relative metrics (the robot's Time): the episode's value as % of the
    expert's on the same episode, where both reached the goal."""
    for world in {r.row["world"] for r in results}:
        rate = study_world(world).rate
        for name, metric in study_world(world).expert_relative.items():
            expert = {r.row["episode_id"]: r.row[metric] for r in results
                      if r.row["world"] == world and r.row["method"] == "expert" and r.row.get(rate)}
            for r in results:
                if r.row["world"] == world:
                    reference = expert.get(r.row["episode_id"])
                    r.row[name] = 100.0 * r.row[metric] / reference if reference and r.row.get(rate) else None


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv, selectable_methods=True)


if __name__ == "__main__":
    sys.exit(main())
