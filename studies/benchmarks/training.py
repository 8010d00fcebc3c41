"""Training throughput per method: ``python -m studies.benchmarks.training``.

Prints the samples per second one core trains (forward, loss, backward and Adam step, as
:func:`dcil_opt.training.train` runs them) for il, sl, dkm and dcil in both worlds, with the
default profile's networks and image sizes; DCIL's ratio to IL against the target of 0.8
(docs/design.md §8); and DCIL with the generated correction
gradient against the autograd one, whichever of the two ``backend="auto"`` picks. Measures, never
asserts: the figures depend on the machine and on what else runs on it.

The samples are the smoke data set's p, targets and measurements (built in a few seconds, or taken
from the cache), repeated to ``--samples``, with random images of the default profile's size: the
network's cost does not depend on what the image shows, nor the correction's on which constraints
are active (both evaluate every row).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import torch

from dcil_opt.correction import generated_correction
from dcil_opt.validation import file_path

from ..framework.estimate import benchmark_data, samples_per_s
from ..framework.models import DEFAULT_CACHE, world_of
from ..framework.profiles import training_setup

METHODS = ("il", "sl", "dkm", "dcil")
TARGET = 0.8  # DCIL samples/s over IL's, one core


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m studies.benchmarks.training", description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=512, help="training samples per epoch (default 512)")
    parser.add_argument("--epochs", type=int, default=2, help="timed epochs per method, after a warm-up one (default 2)")
    parser.add_argument("--worlds", nargs="+", choices=("robot", "driving"), default=["robot", "driving"])
    parser.add_argument("--cache", type=file_path, default=DEFAULT_CACHE, help="data-set cache (default .dcil-cache)")
    return parser


def benchmark_world(name: str, samples: int, epochs: int, cache: Path) -> dict[str, float]:
    """Samples/s of every method in world ``name``, printed as they come; DCIL's under "dcil"
    (the backend auto picks) and under "dcil/autograd" and "dcil/generated"."""
    world = world_of(name)
    data = benchmark_data(name, samples, cache)
    validation = benchmark_data(name, min(samples, 64), cache, seed=1)
    dcil = training_setup(name, "dcil", "default").training
    print(f"{name} ({dcil.network.encoder}, {data.images.shape[-1]} px, batch {dcil.batch_size}), one core:")
    rates = {}
    for method in METHODS[:-1]:
        rates[method] = samples_per_s(world, training_setup(name, method, "default").training, data, validation, epochs)
        print(f"  {method:5s} {rates[method]:7.0f} samples/s")
    for backend in ("autograd", "generated"):
        config = replace(dcil, correction=replace(dcil.correction, backend=backend))
        rates[f"dcil/{backend}"] = samples_per_s(world, config, data, validation, epochs)
        print(f"  dcil  {rates[f'dcil/{backend}']:7.0f} samples/s with the {backend} correction gradient")
    auto = "generated" if generated_correction(world.nlp(), dcil.correction, torch.device("cpu")) else "autograd"
    rates["dcil"] = rates[f"dcil/{auto}"]
    ratio = rates["dcil"] / rates["il"]
    print(f"  DCIL / IL = {ratio:.2f} with {auto} (the default; target {TARGET}: "
          f"{'meets' if ratio >= TARGET else 'misses'}); generated / autograd = "
          f"{rates['dcil/generated'] / rates['dcil/autograd']:.2f}")
    return rates


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.samples < 2 or args.epochs < 1:
        print("error: --samples must be >= 2 and --epochs >= 1", file=sys.stderr)
        return 2
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # per core
    try:
        for name in args.worlds:
            benchmark_world(name, args.samples, args.epochs, args.cache)
    finally:
        torch.set_num_threads(threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
