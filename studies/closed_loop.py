"""Closed-loop performance of every method in both worlds (paper Tables I and II; docs/design.md §6):
``python -m studies.closed_loop``.

Robot: goal reaching rate (GRR), collision rate (CR), time as % of the expert's (DWA) on the same
episode, kinematic constraint violations (KCV). Driving, on routes of the unseen test town:
success rate, driving score, route completion, infraction penalty and infractions per km
(layout collisions, red lights, blocked, outside lane, wrong lane), with Roach's coefficients.
"""

from __future__ import annotations

import sys
from typing import Sequence

from dcil_opt.methods import TRAINED_METHODS
from reports import Report, Table, bar_chart, method_label

from .collect import cell, error_lines, failure_table, group, metric_bars, per_km, worlds_section
from .episodes import ALL_METHODS, MODEL_OF, EpisodeTask, Scenario
from .runner import StudyRun, document, main as run_main, title_facts, write_outputs

STUDY = "closed_loop"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 3}
TRAINED = TRAINED_METHODS


def closed_loop_scenarios(profile: str) -> list[Scenario]:
    """Normal (feasible) starts: unseen robot episodes and routes of the test town."""
    if profile == "smoke":
        return [Scenario("robot", 0, time_limit_s=2.0), Scenario("driving", 0, route_length_m=30.0, time_limit_s=1.5)]
    # Time caps of about twice the expert's time (robot: 26 s on average; car: 15-31 s per 100 m,
    # with the lights): a stuck method then ends by timeout instead of idling through the worlds'
    # own blocked windows (20 s, 45 s).
    if profile == "default":
        robot_episodes, routes, length, robot_limit, driving_limit = 30, 4, 80.0, 50.0, 35.0
    else:
        robot_episodes, routes, length, robot_limit, driving_limit = 76, 25, 300.0, 90.0, None
    return ([Scenario("robot", i, time_limit_s=robot_limit) for i in range(robot_episodes)]
            + [Scenario("driving", r, town_seed=r % 2, route_length_m=length, time_limit_s=driving_limit)
               for r in range(routes)])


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
                chosen = {m: paths[(scenario.world, seed, m)] for m in trained} if learned else {}
                tasks.append(EpisodeTask(scenario, method, chosen, seed, norm if learned else ""))
    return tasks, list(zip(setups, models))


def run(run: StudyRun) -> list[str]:
    starts = run.options.in_worlds(closed_loop_scenarios(run.options.profile))
    tasks, trained = episode_tasks(run, starts, ALL_METHODS, TRAINED, with_expert=True)
    results = run.episodes(tasks)
    _add_time_percent(results)
    grouped = group(results)
    section = worlds_section(grouped, extra={"robot": ("time_percent_of_expert",)})
    if "driving" in section:
        for method, entry in section["driving"]["methods"].items():
            entry["aggregate"] = per_km(entry["episodes"])
    config = {"scenarios": starts, "methods": ("expert",) + ALL_METHODS,
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}": str(m.path) for s, m in trained}}
    result = document(run, section, config)
    report = Report("Closed-loop performance", title_facts(result))
    if "robot" in section:
        report.add_table(table_one(section["robot"]))
    if "driving" in section:
        report.add_table(table_two(section["driving"]))
    for world in section:
        report.add_table(failure_table(world, section[world], STUDY))
    panels = []
    if "robot" in section:
        panels.append(("robot: goal reaching rate", metric_bars(section["robot"], "goal_reached", 100.0)))
    if "driving" in section:
        panels.append(("driving: driving score", metric_bars(section["driving"], "driving_score")))
    report.add_figure("closed_loop_scores", bar_chart(panels, "[%]", ylim=(0, 105)),
                      "Closed-loop scores per method: robot goal reaching rate and driving score (mean over "
                      "episodes and seeds; error bars: 95 % CI, Wilson for the rate, Student t for the score; "
                      "none where fewer than 2 episodes leave it undefined).")
    write_outputs(run, result, config, report)
    return error_lines(section) + summary_lines(section)


def _add_time_percent(results) -> None:
    """Robot Time: the episode's duration as % of the expert's on the same episode (both at the goal)."""
    expert = {r.row["episode_id"]: r.row["duration_s"] for r in results
              if r.row["world"] == "robot" and r.row["method"] == "expert" and r.row.get("goal_reached")}
    for r in results:
        if r.row["world"] == "robot":
            reference = expert.get(r.row["episode_id"])
            r.row["time_percent_of_expert"] = (100.0 * r.row["duration_s"] / reference
                                               if reference and r.row.get("goal_reached") else None)


def table_one(section) -> Table:
    rows = []
    for method, entry in section["methods"].items():
        m = entry["metrics"]
        kcv = m["kcv_percent"]["mean"]
        count = sum(row.get("kcv_count", 0) for row in entry["episodes"])
        rows.append((method_label(method), cell(m["goal_reached"], 100.0), cell(m["collision"], 100.0),
                     cell(m["time_percent_of_expert"]),
                     "–" if kcv is None else f"{kcv:.2f} ({count})"))
    return Table("table1_robot", "Closed loop, robot world (paper Table I): GRR ↑, CR ↓, Time (% of the expert's "
                 "time on the episodes both finished) ↓, KCV (% of checks, tolerance 1e-4; total count) ↓. Mean ± std "
                 "over episodes and seeds.", ("method", "GRR [%]", "CR [%]", "Time [%]", "KCV [% (#)]"), tuple(rows))


def table_two(section) -> Table:
    rows = []
    for method, entry in section["methods"].items():
        m, rates = entry["metrics"], entry.get("aggregate", per_km(entry["episodes"]))
        rows.append((method_label(method), cell(m["success"], 100.0), cell(m["driving_score"]), cell(m["route_completion_percent"]),
                     cell(m["infraction_penalty_percent"]), rates["collision_layout_per_km"],
                     rates["red_light_per_km"], rates["blocked_per_km"], rates["outside_lane_per_km"],
                     rates["wrong_lane_per_km"]))
    return Table("table2_driving", "Closed loop, driving world on the unseen test town (paper Table II): success, "
                 "driving score, route completion, infraction penalty (%, ↑; mean ± std over routes and seeds) and "
                 "infractions per km driven (↓).",
                 ("method", "success [%]", "DS [%]", "RC [%]", "IP [%]", "coll. [/km]", "red [/km]",
                  "blocked [/km]", "outside [/km]", "wrong [/km]"), tuple(rows))


def summary_lines(section) -> list[str]:
    lines = []
    if "robot" in section:
        lines.append("robot: method  GRR  CR  Time  KCV%")
        for method, entry in section["robot"]["methods"].items():
            m = entry["metrics"]
            lines.append(f"  {method:<16} {_f(m['goal_reached'], 100)} {_f(m['collision'], 100)} "
                         f"{_f(m['time_percent_of_expert'])} {_f(m['kcv_percent'])}")
    if "driving" in section:
        lines.append("driving: method  success  DS  RC")
        for method, entry in section["driving"]["methods"].items():
            m = entry["metrics"]
            lines.append(f"  {method:<16} {_f(m['success'], 100)} {_f(m['driving_score'])} "
                         f"{_f(m['route_completion_percent'])}")
    return lines


def _f(summary, scale: float = 1.0) -> str:
    return "   n/a" if summary["mean"] is None else f"{summary['mean'] * scale:6.1f}"


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv)


if __name__ == "__main__":
    sys.exit(main())
