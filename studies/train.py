"""Train one learned planner: ``python -m studies.train --world robot --method dcil --out DIR``.

Builds (or reuses from the cache) the expert data set of the profile, renders its images, trains
the method (paper Algorithm 1) and writes ``DIR/METHOD.pt`` with its training log (also as
``DIR/METHOD.log.json``). ``python -m solvers METHOD --model DIR/METHOD.pt --instance FILE`` then
plans with it.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from tqdm import tqdm

from dcil_opt.methods import TRAINED_METHODS
from dcil_opt.training import save_checkpoint, train
from dcil_opt.validation import file_path, one_line
from sims.datasets import build_dataset

from .models import DEFAULT_CACHE, rendered_data, world_of
from .profiles import PROFILES, observation_spec, training_setup
from .runner import EXIT_USAGE, OneLineParser, UsageError
from .worlds import STUDY_WORLDS

TRAINABLE = TRAINED_METHODS  # dkm-corr and qp plan with the dkm model, the hybrids with dcil's


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m studies.train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", choices=tuple(STUDY_WORLDS), required=True)
    parser.add_argument("--method", choices=TRAINABLE, required=True)
    parser.add_argument("--profile", choices=PROFILES, default="default")
    parser.add_argument("--out", type=file_path, required=True, help="folder for METHOD.pt and its log")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", type=file_path, default=DEFAULT_CACHE, help="data-set, image and model cache (default .dcil-cache)")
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
    bar = tqdm(total=setup.dataset.total_episodes, desc="expert episodes", disable=not progress, leave=False)
    splits = build_dataset(setup.dataset, args.cache, progress=lambda done, total: bar.update(done - bar.n))
    bar.close()
    if len(splits.train) < 2 or len(splits.validation) < 1:
        print(f"error: --profile: data set {splits.key} is too small to train on", file=sys.stderr)
        return EXIT_USAGE
    world = world_of(args.world)
    training = replace(setup.training, progress=progress)
    policy, log = train(world, training, rendered_data(splits.train, "train", args.cache, progress),
                        rendered_data(splits.validation, "validation", args.cache, progress))
    out = Path(args.out)
    extra = {"dataset_key": splits.key, "profile": args.profile, "seed": args.seed,
             "raster": setup.dataset.raster_spec.__dict__}
    save_checkpoint(out / f"{args.method}.pt", policy, world, log, extra, observation=observation_spec(setup))
    (out / f"{args.method}.log.json").write_text(json.dumps({"log": log, **extra}, indent=1))
    best = min(entry["val_loss"] for entry in log)
    print(f"{args.method} ({args.world}, {args.profile}): {len(splits.train)} training samples, "
          f"validation loss {log[0]['val_loss']:.4f} after epoch 1 -> best {best:.4f}; wrote {out / (args.method + '.pt')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
