"""The common runner of the studies: CLI flags (docs/design.md §6), output layout, training through the
cache, the results document, the report and the one-screen summary.

Every study is ``python -m studies.NAME [--profile smoke|default|paper] [--out DIR] [--seeds N]
[--executor serial|process|dask] [--scheduler ADDRESS] [--workers N] [--device cpu|cuda] [--cache DIR]
[--zoo DIR] [--retrain] [--quiet] [--animate N] [--dry-run]``. A model comes from the cache, else the
model zoo, else it is trained; the study prints where each came from. User errors print one line naming the flag and exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import functools
import hashlib
import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from dcil_opt.atomic import write_atomic
from dcil_opt.methods import METHODS, PLANNER_METHODS, TRAINED_METHODS
from dcil_opt.validation import file_path, one_line
from reports import Report, report_from_record, report_record
from sims.trackers import tracker_settings

from ..worlds import STUDY_WORLDS, study_world
from ..zoo import DEFAULT_ZOO, ZooIntegrityError
from . import episodes as episode_module
from .estimate import (DryRunFinished, ModelEstimate, TrainingEstimator, device_description, estimate_lines,
                       placeholder_model)
from .executors import EXECUTORS, Executor, PersistedTask, run_persisted
from .models import (DEFAULT_CACHE, TrainedModel, TrainingJob, chain_stages, prepare_training_data, stored_model,
                     train_job)
from .profiles import PROFILES, TrainingSetup, training_setup, with_norm
from .results import SCHEMA_VERSION, git_commit, plain, software_versions, validate

EXIT_USAGE = 2


ALL_WORLDS = tuple(STUDY_WORLDS)  # the worlds --worlds may name
# The worlds a study runs unless --worlds names others (a world may stay out until it is named).
DEFAULT_WORLDS = tuple(name for name, suite in STUDY_WORLDS.items() if suite.default_study)


class UsageError(Exception):
    """A user error: one line on stderr, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are a :class:`UsageError` (one line, exit 2 from ``main``)
    instead of argparse's usage text and exit."""

    def error(self, message: str) -> None:
        raise UsageError(message)


@dataclass(frozen=True)
class StudyOptions:
    study: str
    profile: str
    out: Path
    seeds: tuple[int, ...]
    executor: str
    scheduler: str | None
    workers: int | None
    device: str
    cache: Path
    progress: bool
    animate: int = 0  # the first N episodes are also written as GIFs under OUT/animations/
    dry_run: bool = False  # estimate the training time of every model instead of training and running
    worlds: tuple[str, ...] = DEFAULT_WORLDS  # the worlds whose scenarios the study runs
    methods: tuple[str, ...] = PLANNER_METHODS  # the methods it runs (--methods), in the catalogue's order
    zoo: Path | None = DEFAULT_ZOO  # the model zoo looked in after the cache; None with --retrain
    replot: bool = False  # draw the report of out/ again from its results.json, and nothing else

    @property
    def trained_methods(self) -> tuple[str, ...]:
        """The trained methods whose models :attr:`methods` plan with (only those are trained)."""
        needed = {METHODS[method].trained_model for method in self.methods}
        return tuple(method for method in TRAINED_METHODS if method in needed)

    def in_worlds(self, scenarios: Sequence[Any]) -> list[Any]:
        """The scenarios of the chosen worlds, in their order."""
        return [scenario for scenario in scenarios if scenario.world in self.worlds]


def build_parser(study: str, description: str, default_seeds: Mapping[str, int],
                 selectable_worlds: bool = True, selectable_methods: bool = False) -> argparse.ArgumentParser:
    parser = OneLineParser(prog=f"python -m studies.{study}", description=description,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--profile", choices=PROFILES, default="default",
                        help="smoke: plumbing check in about a minute; default: the smallest sizes measured to give "
                             "learners that do their task (hours on a 2-core laptop; --dry-run estimates them); "
                             "paper: the paper's sizes (for a GPU). Default: default")
    parser.add_argument("--out", type=file_path, default=None,
                        help=f"output folder (default: results/{study}-PROFILE); holds report.pdf, figures/, "
                             "tables/, results.json, config.json")
    seeds = ", ".join(f"{k} {v}" for k, v in default_seeds.items())
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"number of training seeds, 0..N-1 (default per profile: {seeds})")
    if selectable_worlds:
        parser.add_argument("--worlds", nargs="+", choices=ALL_WORLDS, default=list(DEFAULT_WORLDS),
                            help=f"run the scenarios of these worlds only (default: {' '.join(DEFAULT_WORLDS)}); "
                                 "only their models are trained")
    if selectable_methods:
        parser.add_argument("--methods", nargs="+", choices=PLANNER_METHODS, default=list(PLANNER_METHODS),
                            metavar="METHOD", help="run only these methods (default: all of "
                            f"{', '.join(PLANNER_METHODS)}); only the models they plan with are trained")
    parser.add_argument("--executor", choices=EXECUTORS, default="process",
                        help="serial: this process; process: a pool on local cores (default); dask: a "
                             "dask.distributed cluster. Results are identical either way")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --executor dask: the address of an existing dask.distributed scheduler "
                             "(e.g. tcp://host:8786; its workers need dcil-opt installed); without it, a "
                             "LocalCluster")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of --executor process (default: the number of CPU cores)")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                        help="torch device for training (default cpu); closed-loop inference runs on the CPU")
    parser.add_argument("--cache", type=file_path, default=DEFAULT_CACHE,
                        help="cache of data sets, rendered images and trained models, shared by all studies "
                             "(default .dcil-cache, or $DCIL_OPT_CACHE)")
    parser.add_argument("--zoo", type=file_path, default=DEFAULT_ZOO,
                        help="model zoo looked in when the cache lacks a model (default: the repository's models/, "
                             "or $DCIL_OPT_ZOO)")
    parser.add_argument("--retrain", action="store_true",
                        help="ignore the zoo: train every model the cache lacks (for the cold figure, with an "
                             "empty --cache)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--replot", action="store_true",
                        help="draw the report in --out again from its results.json (figures, tables, PDF) with this "
                             "version's figure code; trains and runs nothing")
    parser.add_argument("--animate", type=int, default=0, metavar="N",
                        help="also write the first N episodes as top-down GIF animations to OUT/animations/")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the estimated per-epoch and total training time of every model the study "
                             "would train (e.g. with --profile paper, to size a GPU run) and exit; trains nothing "
                             "and runs no episode, and of the data sets builds only the smoke one the rates are "
                             "measured on")
    return parser


def parse_options(study: str, description: str, argv: Sequence[str] | None, default_seeds: Mapping[str, int],
                  selectable_worlds: bool = True, selectable_methods: bool = False) -> StudyOptions:
    args = build_parser(study, description, default_seeds, selectable_worlds, selectable_methods).parse_args(argv)
    seeds = args.seeds if args.seeds is not None else default_seeds[args.profile]
    if seeds < 1:
        raise UsageError(f"--seeds: must be >= 1, got {seeds}")
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler: only with --executor dask")
    if args.animate < 0:
        raise UsageError(f"--animate: must be >= 0, got {args.animate}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    if args.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UsageError("--device: cuda requested but torch sees no GPU")
    out = args.out if args.out is not None else Path("results") / f"{study}-{args.profile}"
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} exists and is not a folder")
    if args.cache.exists() and not args.cache.is_dir():
        raise UsageError(f"--cache: {str(args.cache)!r} exists and is not a folder")
    worlds = tuple(world for world in ALL_WORLDS if world in getattr(args, "worlds", DEFAULT_WORLDS))
    methods = tuple(method for method in PLANNER_METHODS if method in getattr(args, "methods", PLANNER_METHODS))
    return StudyOptions(study, args.profile, out, tuple(range(seeds)), args.executor, args.scheduler, args.workers,
                        args.device, args.cache, not args.quiet, args.animate, args.dry_run, worlds, methods,
                        None if args.retrain else args.zoo, args.replot)


@dataclass
class StudyRun:
    """A running study: its options, executor and the wall time of each phase."""

    options: StudyOptions
    timing: dict[str, float] = field(default_factory=dict)
    estimates: list[ModelEstimate] = field(default_factory=list)  # of every train() call of a dry run

    @functools.cached_property
    def executor(self) -> Executor:
        """The study's executor: one worker pool for all its phases (closed by :func:`main`)."""
        return Executor(self.options.executor, self.options.workers, self.options.progress, self.options.scheduler)

    @contextlib.contextmanager
    def phase(self, name: str) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.timing[f"{name}_s"] = self.timing.get(f"{name}_s", 0.0) + time.perf_counter() - started

    @functools.cached_property
    def estimator(self) -> TrainingEstimator:
        """The dry run's estimator: one per run, so every train() call shares its measured rates."""
        return TrainingEstimator(self.options.cache)

    def setup(self, world: str, method: str, seed: int, norm: str = "unsquared") -> TrainingSetup:
        base = training_setup(world, method, self.options.profile, seed, self.options.device)
        return with_norm(base, norm)

    def train(self, setups: Sequence[TrainingSetup]) -> list[TrainedModel]:
        """Trained models of ``setups``, one per setup: its last DAgger round's model where it has
        a DAgger stage. A chain whose last model is in the cache or the zoo is taken from there and
        none of its stages is built; the others are trained stage by stage: each stage first
        prepares its data sets and images (expert and on-policy episodes and image chunks on the
        executor), then runs its training jobs on the executor. Prints where each model came from.
        A dry run estimates each setup instead and returns models that cannot be loaded."""
        if self.options.dry_run:
            self.estimates += [estimate for setup in setups for estimate in self.estimator.estimates(setup)]
            return [placeholder_model(setup) for setup in setups]
        models = [stored_model(chain_stages(setup)[-1][0], self.options.cache, self.options.zoo) for setup in setups]
        missing = [i for i, model in enumerate(models) if model is None]
        for i, model in zip(missing, self._train_chains([setups[i] for i in missing])):
            models[i] = model
        for setup, model in zip(setups, models):
            print(f"model {model_label(setup)}: {model.describe()}", flush=True)
        return models

    def _train_chains(self, setups: Sequence[TrainingSetup]) -> list[TrainedModel]:
        if not setups:
            return []
        stages = [[model] for model in self._train_stage([setup.first_stage for setup in setups])]
        for round_ in range(1, max(setup.dagger_rounds for setup in setups) + 1):
            going_on = [i for i, setup in enumerate(setups) if setup.dagger_rounds >= round_]
            trained = self._train_stage([setups[i].dagger_round([model.key for model in stages[i]]) for i in going_on])
            for i, model in zip(going_on, trained):
                stages[i].append(model)
        return [models[-1] for models in stages]

    def _train_stage(self, setups: Sequence[TrainingSetup]) -> list[TrainedModel]:
        cache = self.options.cache
        with self.phase("data"):
            for spec in dict.fromkeys(s.dataset for s in setups):
                prepare_training_data(spec, cache, self.options.progress, self.executor,
                                      learner=episode_module.learner_factory(cache, spec.world, self.options.zoo))
        with self.phase("training"):
            zoo = None if self.options.zoo is None else str(self.options.zoo)
            jobs = [TrainingJob(setup, str(cache), zoo) for setup in setups]
            return self.executor.map(train_job, jobs, "training")

    @property
    def work_folder(self) -> Path:
        """Finished episodes of an interrupted run (removed when the study completes)."""
        return self.options.out / ".work"

    def stop_if_dry_run(self) -> None:
        """End a dry run where the study would first use its trained models: raises
        :class:`DryRunFinished` with the estimates of every model trained so far."""
        if self.options.dry_run:
            raise DryRunFinished(estimate_lines(self.estimates, device_description(self.options.device)))

    def episodes(self, tasks: Sequence[Any]) -> list[Any]:
        """Run episode tasks on the executor; each finished one is stored, so a rerun of an
        interrupted study only runs what is missing. A dry run ends here (:meth:`stop_if_dry_run`)."""
        self.stop_if_dry_run()
        chosen = self.options.animate
        folder = self.options.out / "animations"
        tasks = [dataclasses.replace(task, animation=str(folder / f"{k:03d}-{episode_module.task_name(task)}.gif"))
                 for k, task in enumerate(tasks[:chosen])] + list(tasks[chosen:])
        with self.phase("episodes"):
            jobs = [PersistedTask(episode_module.run_episode_task, task,
                                  str(self.work_folder / "episodes" / f"{task_key(task)}.pkl")) for task in tasks]
            return self.executor.map(run_persisted, jobs, "episodes")


def model_label(setup: TrainingSetup) -> str:
    """``world/seedN/method`` (with ``/squared`` for a squared-loss model): a model's name in the
    study's log lines."""
    norm = setup.training.loss.norm
    return (f"{setup.dataset.world}/seed{setup.training.seed}/{setup.training.method}"
            + ("" if norm == "unsquared" else f"/{norm}"))


def task_key(task: Any) -> str:
    """A stable name for a task's stored result: the hash of its content."""
    return hashlib.sha256(json.dumps(plain(task), sort_keys=True).encode()).hexdigest()[:24]


def document(run: StudyRun, worlds: Mapping[str, Any], config: Mapping[str, Any],
             comparisons: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The results.json document (validated against the schema before it is written)."""
    options = run.options
    result = {
        "schema_version": SCHEMA_VERSION,
        "study": options.study,
        "profile": options.profile,
        "seeds": list(options.seeds),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "versions": software_versions(),
        # The closed loop's tracker and its solvers' settings are part of every figure: recorded as
        # the study runs them.
        "config": plain({**config, "trackers": {world: tracker_settings(study_world(world).sim.tracker())
                                                for world in worlds},
                         "solvers": {kind.value: options for kind, options in episode_module.STUDY_OPTIONS.items()}}),
        "worlds": plain(worlds),
        "timing": plain(run.timing),
    }
    if comparisons is not None:
        result["comparisons"] = plain(comparisons)
    validate(result)
    return result


def title_facts(result: Mapping[str, Any]) -> dict[str, str]:
    versions = result["versions"]
    return {
        "study": result["study"], "profile": result["profile"],
        "seeds": ", ".join(map(str, result["seeds"])), "date": result["created"],
        "git commit": result["git_commit"],
        "versions": ", ".join(f"{k} {v}" for k, v in versions.items()),
        "planner errors": _planner_errors(result["worlds"]),
    }


def _planner_errors(worlds: Mapping[str, Any]) -> str:
    """Episodes whose planner raised, per world and method (they count as failures everywhere)."""
    counts = []
    for world, entry in worlds.items():
        for method, data in entry["methods"].items():
            errors = sum(bool(row.get("planner_error")) for row in data["episodes"])
            if errors:
                counts.append(f"{world}/{method}: {errors} of {len(data['episodes'])} episodes")
    return "; ".join(counts) if counts else "none"


def write_outputs(run: StudyRun, result: dict[str, Any], report: Report) -> list[Path]:
    """Write the report and results.json (with the report's record, for ``--replot``) and
    config.json; the finished episodes of an interrupted run are removed."""
    out = run.options.out
    with run.phase("report"):
        files = report.write(out)
    result["timing"] = plain(run.timing)
    result["report"] = report_record(report)
    validate(result)
    files.append(_write_json(out / "results.json", result))
    shutil.rmtree(run.work_folder, ignore_errors=True)  # complete: nothing left to resume
    files.append(_write_json(out / "config.json", {"study": run.options.study, "profile": run.options.profile,
                                                   "options": plain({k: str(v) if isinstance(v, Path) else v for k, v
                                                                     in dataclasses.asdict(run.options).items()}),
                                                   "config": result["config"]}))
    return files


def replot(options: StudyOptions) -> list[Path]:
    """Draw the report of ``options.out`` again from its results.json (figures, tables and the
    PDF), with this version's figure code: no model is loaded and no episode run. A folder with
    no results.json of this study, or one written before results.json kept its report, raises
    :class:`UsageError`."""
    path = options.out / "results.json"
    try:
        result = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise UsageError(f"--replot: cannot read {str(path)!r} ({error})") from error
    if result.get("study") != options.study:
        raise UsageError(f"--replot: {str(path)!r} holds the results of {result.get('study')!r}, not {options.study!r}")
    if "report" not in result:
        raise UsageError(f"--replot: {str(path)!r} predates the report record (schema "
                         f"{result.get('schema_version')}); run the study again")
    try:
        report = report_from_record(result["report"])
    except (ValueError, TypeError, KeyError) as error:
        raise UsageError(f"--replot: the report record of {str(path)!r} does not decode ({error})") from error
    report.facts = {**report.facts, "drawn again": f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}"
                                                   f", commit {git_commit()}"}
    return report.write(options.out)


def _write_json(path: Path, data: Any) -> Path:
    return write_atomic(path, json.dumps(data, indent=1, allow_nan=False))


def main(study: str, description: str, default_seeds: Mapping[str, int],
         run_study: Callable[[StudyRun], list[str]], argv: Sequence[str] | None = None,
         selectable_worlds: bool = True, selectable_methods: bool = False) -> int:
    """Parse the flags, run the study and print its summary; user errors exit 2 with one line.
    ``selectable_worlds``: whether the study takes ``--worlds`` (a study that needs both does not);
    ``selectable_methods``: whether it takes ``--methods`` (a study of fixed methods does not)."""
    try:
        options = parse_options(study, description, argv, default_seeds, selectable_worlds, selectable_methods)
    except UsageError as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    started = time.perf_counter()
    if options.replot:
        try:
            files = replot(options)
        except UsageError as error:
            print(f"error: {one_line(str(error))}", file=sys.stderr)
            return EXIT_USAGE
        print(f"{study}: report drawn again from {options.out / 'results.json'} in "
              f"{time.perf_counter() - started:.0f} s ({len(files)} files)")
        return 0
    run = StudyRun(options)
    try:
        with run.executor:
            summary = run_study(run)
    except (UsageError, ZooIntegrityError) as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    except DryRunFinished as finished:
        print(f"{study} dry run ({options.profile} profile, seeds {list(options.seeds)}, "
              f"{time.perf_counter() - started:.0f} s): training estimated, no model trained, no episode run")
        for line in finished.lines:
            print(line)
        return 0
    print(f"{study} ({options.profile} profile, seeds {list(options.seeds)}) "
          f"in {time.perf_counter() - started:.0f} s -> {options.out}")
    for line in summary:
        print(line)
    return 0
