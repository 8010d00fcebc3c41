"""Two arms of ``studies.tools.diagnose`` runs compared episode by episode and seed by seed:
``python -m studies.tools.compare --treatment A0.json A1.json A2.json --control B0.json B1.json B2.json``.

Each file is one ``diagnose --out`` document, that is one training seed of one configuration, or
a study's ``results.json`` of one world (e.g. ``closed_loop --worlds robot``: all its training
seeds, the rows of the method ``--label``; two commits' Tables I compared). The rows of the two
arms pair on (training seed, episode). Printed per arm: the world's rate (robot
goals, driving success) per seed, pooled over the episode-seed pairs with Wilson's interval and
over the seeds with Student t (the seed as the unit, :func:`studies.framework.results.summarise_seeds`), the
world's score the same way, and how the episodes ended; then the paired differences, treatment
minus control: Newcombe's interval over the pairs for the rate, Student t for the score, and
Student t over the per-seed differences for both, and the relative change of each mean [%] (the
delta method over the pairs, Student t over the seeds). The episodes of one model fail together,
so the intervals over seeds are the ones that rank two configurations.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from dcil_opt.atomic import write_atomic

from ..framework.collect import failure_counts
from ..framework.pairing import arm_comparison
from ..framework.results import Summary, plain, summarise, summarise_seeds
from ..framework.runner import EXIT_USAGE, OneLineParser, UsageError
from ..worlds import STUDY_WORLDS, study_world

Rows = dict[tuple[int, str], dict[str, Any]]  # (training seed, episode id) -> row


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m studies.tools.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("--treatment", nargs="+", type=Path, required=True, metavar="JSON",
                        help="diagnose --out documents of the changed configuration, one per training seed")
    parser.add_argument("--control", nargs="+", type=Path, required=True, metavar="JSON",
                        help="diagnose --out documents of the configuration it is compared with")
    parser.add_argument("--label", required=True,
                        help="the rows compared: a method, or METHOD/dagger for its DAgger stage (e.g. dcil/dagger)")
    parser.add_argument("--control-label", default=None, help="the control's rows, if another label (default: --label)")
    parser.add_argument("--out", type=Path, default=None, help="also write the summaries as JSON here")
    return parser


def load_arm(paths: Sequence[Path], label: str, option: str) -> tuple[str, Rows]:
    """The world and the rows labelled ``label`` of one arm's documents, keyed by (seed, episode);
    a :class:`UsageError` naming the file and field where one is missing or two share a seed."""
    world, rows, seeds = None, {}, {}
    for path in paths:
        name, labelled = _document_rows(path, label, option)
        if world not in (None, name):
            raise UsageError(f"{option} {path}: world {name!r}, the arm's other documents are {world!r}")
        for seed in sorted({int(row["seed"]) for row in labelled}):
            if seed in seeds:
                raise UsageError(f"{option} {path}: training seed {seed} is also that of {seeds[seed]}")
            seeds[seed] = path
        world = name
        rows.update({(int(row["seed"]), str(row["episode_id"])): row for row in labelled})
    return str(world), rows


def _document_rows(path: Path, label: str, option: str) -> tuple[str, list[dict[str, Any]]]:
    """The world of one document and its rows labelled ``label``, each with its training seed."""
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise UsageError(f"{option} {path}: not a readable diagnose document or results.json ({error})") from error
    if isinstance(document, dict) and isinstance(document.get("worlds"), dict):  # a study's results.json
        if len(document["worlds"]) != 1:
            raise UsageError(f"{option} {path}: a results.json of {len(document['worlds'])} worlds; compare one "
                             "world's (a study run with --worlds WORLD)")
        [(name, section)] = document["worlds"].items()
        _check_world(name, "worlds", path, option)
        labelled = section.get("methods", {}).get(label, {}).get("episodes")
        if not labelled:
            raise UsageError(f"{option} {path}: no rows labelled {label!r}; it has {sorted(section.get('methods', {}))}")
    else:
        try:
            seed, name = int(document["flags"]["seed"]), str(document["flags"]["world"])
        except (KeyError, TypeError, ValueError) as error:
            raise UsageError(f"{option} {path}: no flags.seed / flags.world (not a diagnose --out document)") from error
        _check_world(name, "flags.world", path, option)
        labelled = document.get("rows", {}).get(label)
        if not labelled:
            raise UsageError(f"{option} {path}: no rows labelled {label!r}; it has {sorted(document.get('rows', {}))}")
        labelled = [dict(row, seed=seed) for row in labelled]
    return name, labelled


def _check_world(name: str, field: str, path: Path, option: str) -> None:
    if name not in STUDY_WORLDS:
        raise UsageError(f"{option} {path}: {field} {name!r} is not one of {', '.join(STUDY_WORLDS)}")


def arm_summary(rows: Sequence[Mapping[str, Any]], world: str) -> dict[str, Any]:
    """The arm's rate and score pooled over its episodes and over its seeds, per-seed rates and outcomes."""
    suite = study_world(world)
    metrics = (suite.rate, suite.score)
    seeds = sorted({int(row["seed"]) for row in rows})
    return {"seeds": seeds, "episodes": len(rows),
            "rate_per_seed": [summarise(row[suite.rate] for row in rows if row["seed"] == seed)["mean"]
                              for seed in seeds],
            "pooled": {name: summarise((row.get(name) for row in rows), value_range=suite.value_ranges.get(name))
                       for name in metrics},
            "over_seeds": summarise_seeds(rows, metrics, suite.value_ranges),
            "failures": failure_counts(rows)}


def paired_summary(treatment: Rows, control: Rows, world: str) -> dict[str, Any]:
    """Treatment against control on the shared (seed, episode) pairs, for the world's rate and
    score: the difference and the relative change [%], over the pairs and over the seeds
    (:func:`~studies.framework.pairing.arm_comparison`, laid out by metric)."""
    suite = study_world(world)
    keys = sorted(set(treatment) & set(control))
    result: dict[str, Any] = {"pairs": len(keys), "seeds": sorted({seed for seed, _ in keys})}
    comparison = arm_comparison(treatment, control, world)
    for name in (suite.rate, suite.score):
        result[name] = {part: values[name] for part, values in comparison.items()}
    return result


def _interval(summary: Summary, scale: float, digits: int, sign: str = "") -> str:
    if summary["mean"] is None:
        return "n/a"
    bounds = ("n/a" if summary["ci95_low"] is None else
              f"{scale * summary['ci95_low']:{sign}.{digits}f}, {scale * summary['ci95_high']:{sign}.{digits}f}")
    return f"{scale * summary['mean']:{sign}.{digits}f} [{bounds}]"


def report_lines(name: str, summary: Mapping[str, Any], world: str) -> list[str]:
    suite = study_world(world)
    per_seed = ", ".join(f"{100 * rate:.0f}" for rate in summary["rate_per_seed"])
    lines = [f"{name}: {summary['episodes']} episodes of seeds {summary['seeds']}; {suite.rate} per seed [%]: {per_seed}"]
    for metric, scale, digits in ((suite.rate, 100.0, 0), (suite.score, 1.0, 1)):
        lines.append(f"  {metric}: {_interval(summary['pooled'][metric], scale, digits)} over the episodes "
                     f"({summary['pooled'][metric]['interval']}), {_interval(summary['over_seeds'][metric], scale, digits)}"
                     f" over the seeds")
    lines.append(f"  ended: {summary['failures']}")
    return lines


def difference_lines(summary: Mapping[str, Any], world: str) -> list[str]:
    suite = study_world(world)
    lines = [f"treatment - control, paired on {summary['pairs']} episodes of seeds {summary['seeds']}:"]
    for metric, scale, digits in ((suite.rate, 100.0, 0), (suite.score, 1.0, 1)):
        entry = summary[metric]
        per_seed = ", ".join(f"{scale * d:+.{digits}f}" for d in entry["per_seed"])
        lines.append(f"  {metric}: {_interval(entry['over_pairs'], scale, digits, '+')} over the pairs "
                     f"({entry['over_pairs']['interval']}); per seed {per_seed}: "
                     f"{_interval(entry['over_seeds'], scale, digits, '+')} over the seeds ({entry['over_seeds']['interval']})")
        lines.append(f"  {metric}, relative [%]: {_interval(entry['relative_over_pairs'], 1.0, 1, '+')} over the pairs "
                     f"({entry['relative_over_pairs']['interval']}); "
                     f"{_interval(entry['relative_over_seeds'], 1.0, 1, '+')} over the seeds")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        world, treatment = load_arm(args.treatment, args.label, "--treatment")
        control_world, control = load_arm(args.control, args.control_label or args.label, "--control")
        if control_world != world:
            raise UsageError(f"--control: world {control_world!r}, the treatment's is {world!r}")
        if not set(treatment) & set(control):
            raise UsageError("--treatment and --control share no (training seed, episode) pair")
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE
    document = {"world": world, "treatment": arm_summary(list(treatment.values()), world),
                "control": arm_summary(list(control.values()), world),
                "difference": paired_summary(treatment, control, world)}
    for line in (*report_lines("treatment", document["treatment"], world),
                 *report_lines("control", document["control"], world),
                 *difference_lines(document["difference"], world)):
        print(line)
    if args.out is not None:
        write_atomic(args.out, json.dumps(plain(document), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
