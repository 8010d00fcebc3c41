"""Judging trained models in the closed loop for ``studies.tools.diagnose``: the scenarios, each
label's printed summary, the ``--out`` document, and ``--judge`` (an earlier document's models
judged again under the current code)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from dcil_opt.atomic import write_atomic
from dcil_opt.validation import one_line

from ..worlds import study_world
from .collect import failure_counts
from .episodes import EpisodeTask, Scenario, run_episode_task
from .executors import Executor
from .models import model_path
from .results import summarise_rows
from .runner import UsageError


def scenarios(args: argparse.Namespace) -> list[Scenario]:
    """The closed-loop study's scenarios of ``--world``: ``--scenarios`` of them, with the flags'
    time limit and (driving) test-route length."""
    suite = study_world(args.world)
    return [suite.test_scenario(i, args.time_limit, args.eval_route_length) for i in range(args.scenarios)]


def summary_line(method: str, rows: Sequence[dict[str, Any]], world: str) -> str:
    """One label's printed line: the world's rate with its Wilson interval, its score, collisions
    and how the episodes ended."""
    rate, score = study_world(world).rate, study_world(world).score
    summary = summarise_rows(rows, (rate, score, "collision"), study_world(world).value_ranges)
    r, s, c = summary[rate], summary[score], summary["collision"]
    interval = "undefined" if r["ci95_low"] is None else f"[{100 * r['ci95_low']:.0f}, {100 * r['ci95_high']:.0f}]"
    return (f"{method:6s} {rate} {100 * r['mean']:.0f} % {interval}  {score} {s['mean']:.1f}  "
            f"collision {100 * c['mean']:.0f} %  failures {failure_counts(rows)}")


def judge(args: argparse.Namespace, models: Mapping[str, tuple[str, Path]], seed: int,
          executor: Executor) -> dict[str, list[dict[str, Any]]]:
    """The expert's and every model's episodes on the scenarios (``models``: label -> (method,
    checkpoint); a label is METHOD or METHOD/VARIANT), each label's summary printed; the rows by
    label, the expert's first."""
    starts = scenarios(args)
    tasks = [EpisodeTask(s, "expert", {}) for s in starts]
    tasks += [EpisodeTask(s, method, {method: str(path)}, seed, label.partition("/")[2])
              for label, (method, path) in models.items() for s in starts]
    started = time.perf_counter()
    results = executor.map(run_episode_task, tasks, "episodes")
    print(f"episodes {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    by_label: dict[str, list[dict[str, Any]]] = {}
    for result in results:
        by_label.setdefault(result.row["method"], []).append(result.row)
    for label, rows in by_label.items():
        print(summary_line(label, rows, args.world), flush=True)
    return by_label


def write_document(args: argparse.Namespace, document: dict[str, Any], rows: Mapping[str, list[dict[str, Any]]]) -> None:
    """``document`` with the episodes' rows (their timing left out) written to ``--out``."""
    document["rows"] = {label: [{k: v for k, v in row.items() if k != "timing"} for row in label_rows]
                        for label, label_rows in rows.items()}
    write_atomic(Path(args.out), json.dumps(document, indent=1, default=str))


def judge_again(args: argparse.Namespace) -> int:
    """``--judge DOC.json``: the models an earlier document names, from the cache, on this run's
    scenarios; its data-set and training records are carried over, the rows are new."""
    try:
        earlier = json.loads(Path(args.judge).read_text())
        models, seed, world = dict(earlier["models"]), int(earlier["flags"]["seed"]), earlier["flags"]["world"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise UsageError(f"--judge: {args.judge} is not a studies.tools.diagnose --out document with 'models' "
                         f"({one_line(str(error))})") from error
    if world != args.world:
        raise UsageError(f"--judge: {args.judge} judged {world!r} models, not --world {args.world!r}")
    checkpoints = {label: (label.partition("/")[0], model_path(args.cache, label.partition("/")[0], key))
                   for label, key in models.items()}
    for label, (method, path) in checkpoints.items():
        if not path.exists():
            raise UsageError(f"--judge: no {method!r} model {models[label]} ({label}) in the cache {args.cache}")
    with Executor("process", args.workers, progress=False) as executor:
        rows = judge(args, checkpoints, seed, executor)
    if args.out is not None:
        carried = {name: earlier[name] for name in ("dataset", "samples", "datasets", "logs") if name in earlier}
        # The judged models' seed and methods, not this command's defaults (compare reads them).
        flags = dict(vars(args), seed=seed, methods=sorted({label.partition("/")[0] for label in models}))
        write_document(args, {"flags": flags, "judged_from": {"document": str(args.judge), "flags": earlier["flags"]},
                              **carried, "models": models}, rows)
    return 0
