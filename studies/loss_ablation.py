"""The soft loss' norm (the paper's Sec. V-C, "Discussion"; docs/design.md §6): ``python -m studies.loss_ablation``.

SL and DCIL are trained with the unsquared soft loss (the default, as DC3's code and the paper)
and with the squared one, for several seeds, and driven closed loop in both worlds. Reported:
mean ± std per method and norm, the paired difference squared - unsquared (same seed, same
episode) with its 95 % confidence interval (Newcombe's paired interval for rates, Student t on
the differences otherwise), and the training curves (loss, violation).
"""

from __future__ import annotations

import sys
from collections import defaultdict
from typing import Sequence

import numpy as np

from reports import Interval, Report, Series, Table, line_plot, method_label

from .closed_loop import closed_loop_scenarios, episode_tasks
from .collect import error_lines, group, metric_table, worlds_section
from .results import paired_difference
from .runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .worlds import study_world

STUDY = "loss_ablation"
DEFAULT_SEEDS = {"smoke": 1, "default": 2, "paper": 5}
METHODS = ("sl", "dcil")
NORMS = ("unsquared", "squared")
RATE_METRICS = ("goal_reached", "collision", "success")  # booleans: reported in %


def _key_metrics(world: str) -> tuple[str, ...]:
    """The metrics each world's paired difference is taken on, its headline first (the world's suite's)."""
    return tuple(metric for _, metric in study_world(world).key_metrics)


def run(run: StudyRun) -> list[str]:
    starts = run.options.in_worlds(closed_loop_scenarios(run.options.profile))
    tasks, trained = [], []
    for norm in NORMS:
        more_tasks, more_trained = episode_tasks(run, starts, METHODS, METHODS, with_expert=False, norm=norm)
        tasks += more_tasks
        trained += [(setup, model, norm) for setup, model in more_trained]
    results = run.episodes(tasks)
    grouped = group(results)
    section = worlds_section(grouped)
    comparisons = paired_comparisons(section)
    curves = training_curves(trained)
    config = {"scenarios": starts, "methods": METHODS, "norms": NORMS,
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}/{norm}": str(m.path)
                         for s, m, norm in trained}}
    result = document(run, section, config, {"squared_minus_unsquared": comparisons, "training_curves": curves})
    report = Report("Soft-loss norm: unsquared vs squared", title_facts(result))
    for world in section:
        columns = [(name, metric, 100.0 if metric in RATE_METRICS else 1.0)
                   for name, metric in study_world(world).key_metrics]
        report.add_table(metric_table(f"loss_ablation_{world}", f"Loss ablation, {world} world: closed-loop metrics "
                                      "per method and norm, mean ± std over episodes and seeds.", section[world],
                                      columns))
        report.add_table(difference_table(world, comparisons[world]))
    for world in section:
        report.add_figure(f"training_curves_{world}", _curve_figure(curves[world]),
                          f"Training curves, {world} world: validation loss and mean inequality violation per "
                          "epoch, mean over seeds (bands: min-max). Solid: unsquared norm; dashed: squared.")
    write_outputs(run, result, report)
    return error_lines(section) + _summary(comparisons)


def _headers(world: str) -> tuple[str, ...]:
    return tuple(header for header, _ in study_world(world).key_metrics)


def paired_comparisons(section) -> dict:
    """squared - unsquared per method and metric, paired by (seed, episode). The rows' values go
    in as they are, so a rate's booleans get the paired interval for proportions."""
    comparisons: dict = {}
    for world, entry in section.items():
        comparisons[world] = {}
        for method in METHODS:
            rows = {norm: {(r["seed"], r["episode_id"]): r for r in entry["methods"].get(f"{method}/{norm}",
                                                                                          {"episodes": []})["episodes"]}
                    for norm in NORMS}
            keys = sorted(set(rows["squared"]) & set(rows["unsquared"]))
            comparisons[world][method] = {
                metric: paired_difference([rows["squared"][k].get(metric) for k in keys],
                                          [rows["unsquared"][k].get(metric) for k in keys])
                for metric in _key_metrics(world)}
    return comparisons


def difference_table(world: str, comparison) -> Table:
    rows = []
    for method, metrics in comparison.items():
        cells: list = [method_label(method)]
        for metric in _key_metrics(world):
            cells.append(Interval.of(metrics[metric], 100.0 if metric in RATE_METRICS else 1.0))
        cells.append(metrics[_key_metrics(world)[0]]["n"])
        rows.append(tuple(cells))
    return Table(f"loss_ablation_{world}_difference",
                 f"Paired difference squared - unsquared, {world} world (same seed and episode): mean and 95 % "
                 "confidence interval (rates, in percentage points: Newcombe's hybrid score interval for paired "
                 "proportions; other metrics: Student t on the differences; n/a: fewer than 2 pairs); n pairs. "
                 "An interval that contains 0 is no evidence of a difference.",
                 ("method", *_headers(world), "pairs"), tuple(rows))


def training_curves(trained) -> dict:
    """Per world and ``method/norm``: per-epoch validation loss and summed mean violation, per seed."""
    curves: dict = defaultdict(lambda: defaultdict(dict))
    for setup, model, norm in trained:
        log = model.log
        violation = [sum(v for k, v in entry.items() if k.startswith("val_violation/")) for entry in log]
        curves[setup.dataset.world][f"{model.method}/{norm}"][str(setup.training.seed)] = {
            "epoch": [entry["epoch"] for entry in log], "val_loss": [entry["val_loss"] for entry in log],
            "val_violation": violation}
    return {world: dict(methods) for world, methods in curves.items()}


def _curve_figure(curves):
    panels = []
    for quantity, title in (("val_loss", "validation loss"), ("val_violation", "mean violation (sum of groups)")):
        series = []
        for label, seeds in curves.items():
            values = np.array([seed[quantity] for seed in seeds.values()])
            epochs = np.array(next(iter(seeds.values()))["epoch"])
            series.append(Series(label, method_label(label), epochs, values.mean(axis=0), band=(values.min(axis=0),
                                                                                  values.max(axis=0))))
        panels.append((title, series))
    return line_plot(panels, "epoch", ["validation loss [-]", "mean violation [m, rad, m/s]"], logy=True)


def _summary(comparisons) -> list[str]:
    lines = ["squared - unsquared (mean [95 % CI], paired by seed and episode):"]
    for world, methods in comparisons.items():
        metric = _key_metrics(world)[0]
        for method, metrics in methods.items():
            d = metrics[metric]
            if d["mean"] is None:
                text = "n/a"
            elif d["ci95_low"] is None:
                text = f"{d['mean']:+.3f} [CI undefined]"
            else:
                text = f"{d['mean']:+.3f} [{d['ci95_low']:+.3f}, {d['ci95_high']:+.3f}] ({d['interval']})"
            lines.append(f"  {world:<8} {method:<5} {metric}: {text} over {d['n']} pairs")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv)


if __name__ == "__main__":
    sys.exit(main())
