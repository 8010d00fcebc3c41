"""The soft loss' norm (the paper's Sec. V-C, "Discussion"; docs/design.md §6): ``python -m studies.loss_ablation``.

SL and DCIL are trained with the unsquared soft loss (the default, as DC3's code and the paper)
and with the squared one, for several seeds, and driven closed loop in both worlds. Reported:
mean ± std per method and norm, the paired difference squared - unsquared (same seed, same
episode) with its 95 % confidence interval (Newcombe's paired interval for rates, Student t on
the differences otherwise), the same over the training seeds (Student t on each seed's difference
of the means), the relative change of each metric's mean, 100 (squared / unsquared - 1) % (the
paper's "drops by about 15 %"; over the pairs with the delta method's interval, over the seeds
with Student t), and the training curves (loss, violation).
"""

from __future__ import annotations

import sys
from collections import defaultdict
from typing import Sequence

import numpy as np

from reports import LinePlot, Report, Series

from .closed_loop import closed_loop_scenarios, episode_tasks
from .framework.collect import error_lines, group, metric_table, worlds_section
from .framework.pairing import arm_comparison, difference_lines, difference_table, keyed_rows, metric_scale
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .worlds import study_world

STUDY = "loss_ablation"
DEFAULT_SEEDS = {"smoke": 1, "default": 2, "paper": 5}
METHODS = ("sl", "dcil")
NORMS = ("unsquared", "squared")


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
              "models": {f"{s.dataset.world}/seed{s.training.seed}/{m.method}/{norm}": m.record()
                         for s, m, norm in trained}}
    result = document(run, section, config, {"squared_minus_unsquared": comparisons, "training_curves": curves})
    report = Report("Soft-loss norm: unsquared vs squared", title_facts(result))
    for world in section:
        columns = [(name, metric, metric_scale(metric)) for name, metric in study_world(world).key_metrics]
        report.add_table(metric_table(f"loss_ablation_{world}", f"Loss ablation, {world} world: closed-loop metrics "
                                      "per method and norm, mean ± std over episodes and seeds.", section[world],
                                      columns))
        report.add_table(difference_table(
            f"loss_ablation_{world}_difference", "squared - unsquared", world,
            *[{method: c[part] for method, c in comparisons[world].items()} for part in ("over_pairs", "over_seeds")],
            relative={method: c["relative_over_pairs"] for method, c in comparisons[world].items()},
            relative_over_seeds={method: c["relative_over_seeds"] for method, c in comparisons[world].items()}))
    for world in section:
        report.add_figure(f"training_curves_{world}", _curve_figure(curves[world]),
                          f"Training curves, {world} world: validation loss and mean inequality violation per "
                          "epoch, mean over seeds over the epochs they all ran (bands: min-max). Dashed (the learned "
                          "methods' line): unsquared norm; dotted: squared.")
    write_outputs(run, result, report)
    over_pairs = {world: {method: c["over_pairs"] for method, c in methods.items()}
                  for world, methods in comparisons.items()}
    relative = {world: {method: c["relative_over_pairs"] for method, c in methods.items()}
                for world, methods in comparisons.items()}
    return (error_lines(section) + difference_lines("squared - unsquared", over_pairs)
            + difference_lines("squared relative to unsquared [%]", relative))


def paired_comparisons(section) -> dict:
    """squared against unsquared per world and method (:func:`~studies.framework.pairing.arm_comparison`):
    every key metric's difference and relative change, paired by (seed, episode) and over the seeds."""
    comparisons: dict = {}
    for world, entry in section.items():
        rows = {label: keyed_rows(data["episodes"]) for label, data in entry["methods"].items()}
        comparisons[world] = {method: arm_comparison(rows.get(f"{method}/squared", {}),
                                                     rows.get(f"{method}/unsquared", {}), world)
                              for method in METHODS}
    return comparisons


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
            # Over the epochs every seed ran: a run that stopped early has a shorter log.
            shared = min(len(seed[quantity]) for seed in seeds.values())
            values = np.array([seed[quantity][:shared] for seed in seeds.values()])
            epochs = np.array(next(iter(seeds.values()))["epoch"][:shared])
            series.append(Series(label, epochs, values.mean(axis=0), band=(values.min(axis=0), values.max(axis=0))))
        panels.append((title, series))
    return LinePlot(panels, "epoch", ["validation loss [-]", "mean violation [m, rad, m/s]"], logy=True)


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv)


if __name__ == "__main__":
    sys.exit(main())
