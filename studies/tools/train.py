"""Train one learned planner: ``python -m studies.tools.train --world robot --method dcil --out DIR``.

Builds (or reuses from the cache) the expert data set of the profile, renders its images, trains
the method (paper Algorithm 1), then its DAgger stage where the profile has one, and writes the
final model as ``DIR/METHOD.pt`` with its training log (also as ``DIR/METHOD.log.json``). A model
already in the cache ($DCIL_OPT_CACHE, default .dcil-cache) or in the model zoo (models/) is taken
from there; every stage trained here is kept in the cache, where the studies find it. ``python -m solvers METHOD --model
DIR/METHOD.pt --instance FILE`` then plans with it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Sequence

from dcil_opt.methods import TRAINED_METHODS
from dcil_opt.validation import file_path, one_line

from ..framework.episodes import learner_factory
from ..framework.models import (DEFAULT_CACHE, TrainedModel, chain_stages, prepare_training_data, stored_model,
                                trained_model)
from ..framework.profiles import PROFILES, TrainingSetup, training_setup
from ..framework.runner import EXIT_USAGE, OneLineParser, UsageError
from ..worlds import STUDY_WORLDS
from ..zoo import DEFAULT_ZOO

TRAINABLE = TRAINED_METHODS  # dkm-corr and qp plan with the dkm model, the hybrids with dcil's


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m studies.tools.train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", choices=tuple(STUDY_WORLDS), required=True)
    parser.add_argument("--method", choices=TRAINABLE, required=True)
    parser.add_argument("--profile", choices=PROFILES, default="default",
                        help="smoke: seconds; default (the default): the studies' models, up to an hour or more "
                             "per driving chain on one core; paper: the paper's sizes")
    parser.add_argument("--out", type=file_path, required=True, help="folder for METHOD.pt and its log")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", type=file_path, default=DEFAULT_CACHE,
                        help="data-set, image and model cache (default .dcil-cache, or $DCIL_OPT_CACHE)")
    parser.add_argument("--zoo", type=file_path, default=DEFAULT_ZOO,
                        help="model zoo looked in when the cache lacks the model (default: the repository's models/)")
    parser.add_argument("--retrain", action="store_true", help="ignore the zoo")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    if args.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            print("error: --device: cuda requested but torch sees no GPU", file=sys.stderr)
            return EXIT_USAGE
    setup = training_setup(args.world, args.method, args.profile, args.seed, args.device)
    progress = not args.quiet
    try:
        models = trained_stages(setup, args.cache, progress, None if args.retrain else args.zoo)
    except ValueError as error:  # "profile: data set ... is too small to train on"; a refused zoo file
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(models[-1].path, out / f"{args.method}.pt")
    extra = {"model_key": models[-1].key, "profile": args.profile, "seed": args.seed,
             "raster": setup.dataset.raster_spec.__dict__, "stages": [key for _, key in chain_stages(setup)],
             "source": models[-1].source.value, "sha256": models[-1].sha256}
    (out / f"{args.method}.log.json").write_text(json.dumps({"log": list(models[-1].log), **extra}, indent=1))
    log = models[-1].log
    rounds = setup.dagger_rounds
    stages = f" after {rounds} DAgger round{'s' if rounds > 1 else ''}" if rounds else ""
    print(f"{args.method} ({args.world}, {args.profile}){stages}: validation loss {log[0]['val_loss']:.4f} after "
          f"epoch 1 -> best {min(entry['val_loss'] for entry in log):.4f}"
          f" ({models[-1].source.value}); wrote {out / (args.method + '.pt')}")
    return 0


def trained_stages(setup: TrainingSetup, cache: str | Path, progress: bool = False,
                   zoo: str | Path | None = DEFAULT_ZOO) -> list[TrainedModel]:
    """The models of ``setup``'s stages, in this process: the first stage's, then each DAgger
    round's where it has a DAgger stage. When the chain's last model is in the cache or the zoo,
    only that one (no stage is built). Otherwise each comes from the cache or the zoo or is trained
    now, its data and images prepared first (with progress bars if ``progress``)."""
    cache = Path(cache)
    final = stored_model(chain_stages(setup)[-1][0], cache, zoo)
    if final is not None:
        return [final]
    learner = learner_factory(cache, setup.dataset.world, zoo)

    def stage(stage_setup: TrainingSetup) -> TrainedModel:
        prepare_training_data(stage_setup.dataset, cache, progress, learner=learner)
        return trained_model(stage_setup, cache, progress, zoo)

    models = [stage(setup.first_stage)]
    for _ in range(setup.dagger_rounds):  # each round driven by the model before it
        models.append(stage(setup.dagger_round([model.key for model in models])))
    return models

if __name__ == "__main__":
    sys.exit(main())
