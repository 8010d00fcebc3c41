"""The model zoo's command: ``python -m studies.zoo status|build|canaries|path``.

- ``status``: every model the default studies need (both default worlds, every learned method,
  seeds 0-2; ``--norms unsquared squared`` adds the loss ablation's), present, missing, stale or
  damaged, with what is left and its estimate.
- ``build``: train what is missing, chain by chain, and publish each finished model into the zoo
  with its manifest entry; ``--budget-min N`` starts no stage after N minutes (see
  ``studies.zoo.build``), then prints what is left.
- ``--dagger-episodes N [--dagger-rounds R]`` (status, build): the chains with a DAgger stage of N
  on-policy episodes per round in place of the profile's. Their models go into the zoo beside the
  ones the studies use now, so a change of the profile is trained in pieces before it is made.
- ``canaries``: train the smoke-size canaries and compare them with ``models/canaries.json``
  (``--write`` records them instead).
- ``path WORLD METHOD``: print the verified file of the zoo model a planner method plans with (DKM's
  for ``dkm-corr`` and ``qp``, DCIL's for the hybrids), for ``python -m solvers METHOD --model``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from typing import Sequence

from dcil_opt.methods import METHODS, TRAINED_METHODS
from dcil_opt.validation import file_path, one_line

from ..framework.executors import EXECUTORS, Executor
from ..framework.models import DEFAULT_CACHE
from ..framework.profiles import PROFILES, DaggerStage
from ..framework.runner import EXIT_USAGE, OneLineParser, UsageError
from ..worlds import STUDY_WORLDS
from .build import build
from .canaries import platform_record, read_canaries, train_canary, write_canaries
from .slots import DEFAULT_STUDY_WORLDS, ZOO_SEEDS, SlotState, slot_key, slot_status, status_lines, study_slots
from .store import DEFAULT_ZOO, Zoo, ZooIntegrityError, ZooSlot


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m studies.zoo", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    commands = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name, help_text in (("status", "list what the zoo holds of what the studies need"),
                            ("build", "train what is missing and publish it into the zoo")):
        sub = commands.add_parser(name, help=help_text)
        sub.add_argument("--profile", choices=PROFILES, default="default")
        sub.add_argument("--seeds", type=int, nargs="+", default=list(ZOO_SEEDS), metavar="SEED",
                         help="training seeds (default: 0 1 2)")
        sub.add_argument("--worlds", nargs="+", choices=tuple(STUDY_WORLDS), default=list(DEFAULT_STUDY_WORLDS))
        sub.add_argument("--methods", nargs="+", choices=TRAINED_METHODS, default=list(TRAINED_METHODS))
        sub.add_argument("--norms", nargs="+", choices=("unsquared", "squared"), default=["unsquared"],
                         help="soft-loss norms; squared: the loss ablation's SL and DCIL (default: unsquared)")
        sub.add_argument("--zoo", type=file_path, default=DEFAULT_ZOO, help="the zoo folder (default: models/)")
        sub.add_argument("--dagger-episodes", type=int, default=None, metavar="N",
                         help="a DAgger stage of N on-policy episodes per round in place of the profile's")
        sub.add_argument("--dagger-rounds", type=int, default=None, metavar="R",
                         help="with --dagger-episodes: its rounds (default 1)")
        if name == "build":
            sub.add_argument("--budget-min", type=float, default=None, metavar="N",
                             help="start no training stage after N minutes (one in progress finishes)")
            sub.add_argument("--cache", type=file_path, default=DEFAULT_CACHE,
                             help="where data sets and every chain's stages are built (default .dcil-cache)")
            sub.add_argument("--executor", choices=EXECUTORS, default="process")
            sub.add_argument("--workers", type=int, default=None, help="worker processes (default: CPU cores)")
            sub.add_argument("--quiet", action="store_true", help="no progress bars")
    canaries = commands.add_parser("canaries", help="train the smoke canaries and compare them with the zoo's")
    canaries.add_argument("--zoo", type=file_path, default=DEFAULT_ZOO)
    canaries.add_argument("--write", action="store_true", help="record the canaries instead of comparing")
    path = commands.add_parser("path", help="print the zoo file a planner method plans with")
    path.add_argument("world", choices=tuple(STUDY_WORLDS))
    path.add_argument("method", choices=tuple(name for name, spec in METHODS.items() if spec.trained_model))
    path.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    path.add_argument("--profile", choices=PROFILES, default="default")
    path.add_argument("--norm", choices=("unsquared", "squared"), default="unsquared")
    path.add_argument("--zoo", type=file_path, default=DEFAULT_ZOO)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "budget_min", None) is not None and args.budget_min <= 0:
            raise UsageError(f"--budget-min: must be > 0, got {args.budget_min}")
        if getattr(args, "workers", None) is not None and args.workers < 1:
            raise UsageError(f"--workers: must be >= 1, got {args.workers}")
        if any(seed < 0 for seed in getattr(args, "seeds", ())):
            raise UsageError(f"--seeds: must be >= 0, got {args.seeds}")
        if getattr(args, "dagger_episodes", None) is not None and args.dagger_episodes < 1:
            raise UsageError(f"--dagger-episodes: must be >= 1, got {args.dagger_episodes}")
        if getattr(args, "dagger_rounds", None) is not None:
            if args.dagger_episodes is None:
                raise UsageError("--dagger-rounds: only with --dagger-episodes")
            if args.dagger_rounds < 1:
                raise UsageError(f"--dagger-rounds: must be >= 1, got {args.dagger_rounds}")
        return {"status": _status, "build": _build, "canaries": _canaries, "path": _path}[args.command](args)
    except (UsageError, ZooIntegrityError) as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE


def _slots(args: argparse.Namespace):
    return study_slots(args.profile, sorted(set(args.seeds)), args.worlds, args.methods, args.norms)


def _dagger(args: argparse.Namespace) -> DaggerStage | None:
    return None if args.dagger_episodes is None else DaggerStage(args.dagger_episodes, rounds=args.dagger_rounds or 1)


def _status(args: argparse.Namespace) -> int:
    for line in status_lines(args.zoo, slot_status(Zoo(args.zoo), _slots(args), _dagger(args))):
        print(line)
    return 0


def _build(args: argparse.Namespace) -> int:
    zoo = Zoo(args.zoo)
    wanted = [s for s in slot_status(zoo, _slots(args), _dagger(args)) if s.state is not SlotState.PRESENT]
    started = time.perf_counter()
    print(f"zoo build: {len(wanted)} model(s) to train" + (f", budget {args.budget_min:g} min" if args.budget_min else ""),
          flush=True)
    with Executor(args.executor, args.workers, not args.quiet) as executor:
        outcomes = build([s.slot for s in wanted], args.cache, args.zoo, executor, args.budget_min,
                         progress=not args.quiet, dagger=_dagger(args))
    for outcome in outcomes:
        state = "published" if outcome.published else f"stopped at the budget after {outcome.stages_done} of {outcome.stages} stages"
        print(f"{outcome.slot.name}: {state} ({outcome.wall_s / 60:.1f} min)")
    print(f"zoo build finished in {(time.perf_counter() - started) / 60:.1f} min")
    for line in status_lines(args.zoo, slot_status(zoo, _slots(args), _dagger(args))):
        print(line)
    return 0


def _canaries(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="dcil-canaries-") as cache:
        trained = {f"{world}/{method}": train_canary(world, method, cache)
                   for world in DEFAULT_STUDY_WORLDS for method in TRAINED_METHODS}
    if args.write:
        print(f"wrote {write_canaries(args.zoo, trained)} ({len(trained)} canaries)")
        return 0
    platform, recorded = read_canaries(args.zoo)
    same = platform == platform_record()
    failures = [problem for name, canary in trained.items()
                if (problem := recorded[name].differences(canary, same) if name in recorded else f"{name}: no canary")]
    for name in trained:
        print(f"{name}: {'ok' if not any(f.startswith(name + ':') for f in failures) else 'CHANGED'}")
    for failure in failures:
        print(failure)
    return 1 if failures else 0


def _path(args: argparse.Namespace) -> int:
    slot = ZooSlot(args.world, METHODS[args.method].trained_model, args.profile, args.seed, args.norm)
    zoo = Zoo(args.zoo)
    entry = zoo.entry(slot_key(slot))
    if entry is None:
        raise UsageError(f"method: the zoo {str(args.zoo)!r} holds no {slot.name} model at this code "
                         f"(python -m studies.zoo build --profile {args.profile} --seeds {args.seed} "
                         f"--worlds {args.world} --methods {slot.method})")
    print(zoo.verified_path(entry))
    return 0


if __name__ == "__main__":
    sys.exit(main())
