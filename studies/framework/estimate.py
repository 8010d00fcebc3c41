"""Training-time estimates of a study's models, for ``--dry-run``: how long a profile's training
would take, without building its data sets or training anything.

A model's estimate is its training samples times its epochs over a training rate measured here:

- samples: the first :data:`ROLLOUTS` expert episodes of the data set's own spec are rolled out
  (:func:`sims.datasets.episode_samples`, seeded as in the real build; a failed episode counts
  with no samples, as in the data set) and their mean, after ``sample_every``, is scaled to the
  episodes :func:`sims.datasets.split_episodes` puts in the training split;
- rate: a warm-up epoch and a timed one on :data:`RATE_SAMPLES` samples at the setup's own network,
  correction, batch size, image size and device, on one torch thread as the studies train
  (:func:`benchmark_data`: the smoke data set's labels, built in the cache if missing, with random
  images; :func:`samples_per_s`, which :mod:`studies.benchmarks.training` measures with too),
  measured once per distinct configuration: seeds and the loss norm do not change the cost of a step.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from dcil_opt import World
from dcil_opt.training import TrainingConfig, TrainingData, train
from sims.datasets import DatasetSpec, build_dataset, episode_samples, split_episodes

from .models import ModelSource, TrainedModel, world_of
from .profiles import TrainingSetup, dagger_stage_name, training_setup

ROLLOUTS = 2  # expert episodes rolled out per data set: 0.3-2 s each at paper size, on this 2-core machine
RATE_SAMPLES = 128  # training samples of the timed epoch
VALIDATION_SAMPLES = 16  # the validation pass is not timed; a few samples keep it short


class DryRunFinished(Exception):
    """Raised where a dry run would first need a trained model or run an episode; carries the
    estimate's printable lines."""

    def __init__(self, lines: Sequence[str]):
        super().__init__("dry run: nothing trained")
        self.lines = list(lines)


@dataclass(frozen=True)
class ModelEstimate:
    """The estimated training time of one model."""

    world: str
    method: str
    seed: int
    norm: str
    train_samples: int
    epochs: int
    epoch_s: float  # training steps of one epoch over the estimated training split
    stage: str = "expert"  # "expert": on the expert's episodes; "dagger", "dagger2", ...: a DAgger round after it

    @property
    def total_s(self) -> float:
        """All epochs, if early stopping ends none sooner."""
        return self.epochs * self.epoch_s


def benchmark_data(world: str, samples: int, cache: Path, seed: int = 0, image_px: int | None = None) -> TrainingData:
    """``samples`` training samples of ``world``: smoke labels, random images of ``image_px`` pixels
    a side (None: the default profile's size), uniform over the world's image values."""
    splits = build_dataset(training_setup(world, "dcil", "smoke", seed).dataset, cache)
    source = splits.train
    index = np.arange(samples) % len(source)
    size = image_px if image_px is not None else training_setup(world, "dcil", "default").dataset.raster_spec.size_px
    rng = np.random.default_rng(seed)
    structure = world_of(world)  # uniform over the world's image values (occupancy 0/1, RGB 0-255)
    low, high = structure.image_value_range
    images = rng.integers(int(low), int(high) + 1, (samples, structure.image_channels, size, size), dtype=np.uint8)
    return TrainingData(images, source.measurements[index], source.parameters[index], source.targets[index])


def samples_per_s(world: World, config: TrainingConfig, data: TrainingData, validation: TrainingData,
                  epochs: int) -> float:
    """The best epoch's training samples/s after a first, warm-up epoch (one-time set-up: CasADi
    maps, allocator), of ``epochs`` timed ones."""
    config = dataclasses.replace(config, epochs=epochs + 1, early_stopping_patience=None, progress=False)
    _, log = train(world, config, data, validation)
    return max(entry["timing_samples_per_s"] for entry in log[1:])


def estimated_train_samples(spec: DatasetSpec, rollouts: int = ROLLOUTS) -> int:
    """The training split's size of the data set ``spec``, from its first ``rollouts`` episodes.
    The training episodes are counted by :func:`split_episodes` itself, which is exact for the few
    episodes of the smaller profiles where 10/12 of them is not (smoke robot: 4 of 6)."""
    counts = []
    for i in range(min(rollouts, spec.n_episodes)):
        samples, _ = episode_samples(spec, i)
        counts.append(0 if samples is None else len(samples["parameters"]))
    train_episodes = len(split_episodes(np.arange(spec.n_episodes), spec.seed)[0])
    return int(round(train_episodes * float(np.mean(counts))))


def device_description(device: str) -> str:
    """Where the rates are measured, in words."""
    if device == "cuda":
        return f"cuda ({torch.cuda.get_device_name()}), 1 torch thread"
    return f"cpu ({os.cpu_count()} cores visible), 1 torch thread"


class TrainingEstimator:
    """Estimates of the models of a study; data-set sizes and training rates are measured once
    each and reused for every seed and norm that shares them."""

    def __init__(self, cache: Path):
        self.cache = Path(cache)  # where the smoke labels of the rate measurement are built
        self._samples: dict[str, int] = {}
        self._rates: dict[str, float] = {}

    def estimates(self, setup: TrainingSetup) -> list[ModelEstimate]:
        """The estimates of the models ``setup`` trains: its first stage's, and each DAgger
        round's where it has a DAgger stage (a round's training split counted as the expert
        episodes' scaled by the episodes it and the rounds before add; the on-policy roll-outs
        themselves are not timed)."""
        spec, training = setup.dataset, setup.training
        key = spec.key()
        if key not in self._samples:
            self._samples[key] = estimated_train_samples(spec)
        stages = [("expert", self._samples[key])]
        for round_ in range(1, setup.dagger_rounds + 1):  # each round adds its episodes to the ones before
            added = round_ * setup.dagger.episodes / spec.n_episodes
            stages.append((dagger_stage_name(round_), int(round(self._samples[key] * (1 + added)))))
        epoch_s = 1.0 / self.rate(setup)  # per sample
        return [ModelEstimate(spec.world, training.method, training.seed, training.loss.norm, samples,
                              training.epochs, samples * epoch_s, stage) for stage, samples in stages]

    def rate(self, setup: TrainingSetup) -> float:
        """Training samples/s of ``setup``'s configuration (measured on its first request)."""
        training = setup.training
        # Seed, norm and the epoch budget leave a step's cost as it is; progress bars are not part of it.
        cost = dataclasses.replace(training, seed=0, epochs=1, progress=False,
                                   loss=dataclasses.replace(training.loss, norm="unsquared"))
        size = setup.dataset.raster_spec.size_px
        key = json.dumps({"world": setup.dataset.world, "image_px": size, "training": dataclasses.asdict(cost)},
                         sort_keys=True, default=str)
        if key not in self._rates:
            world = setup.dataset.world
            data = benchmark_data(world, RATE_SAMPLES, self.cache, image_px=size)
            validation = benchmark_data(world, VALIDATION_SAMPLES, self.cache, image_px=size)
            threads = torch.get_num_threads()
            torch.set_num_threads(1)  # as studies.framework.models trains every model
            try:
                self._rates[key] = samples_per_s(world_of(world), training, data, validation, epochs=1)
            finally:
                torch.set_num_threads(threads)
        return self._rates[key]


def placeholder_model(setup: TrainingSetup) -> TrainedModel:
    """What a dry run returns in place of a trained model: its path lies under the null device,
    where no file can exist, so loading it by accident fails."""
    method = setup.training.method
    return TrainedModel(Path(os.devnull) / "dry-run-not-trained" / f"{method}.pt", "dry-run", method, (),
                        ModelSource.DRY_RUN)


def estimate_lines(estimates: Sequence[ModelEstimate], device: str) -> list[str]:
    """The dry run's table (one row per model), the study's total and how the rates were measured."""
    lines = [f"{'world':<8} {'method':<6} {'stage':<7} {'seed':>4} {'norm':<9} {'est. train samples':>18} "
             f"{'epochs':>6} {'per-epoch [s]':>13} {'model total [min]':>17}"]
    for e in estimates:
        lines.append(f"{e.world:<8} {e.method:<6} {e.stage:<7} {e.seed:>4} {e.norm:<9} {e.train_samples:>18,} "
                     f"{e.epochs:>6} {e.epoch_s:>13.1f} {e.total_s / 60:>17.1f}")
    total = sum(e.total_s for e in estimates) / 60
    lines += [f"study total: {total:.1f} min ({total / 60:.1f} h) of training for {len(estimates)} models, one "
              "after another (the executor's workers train several at once)",
              f"per-epoch time: training steps only, at the samples/s measured on {device} (as the studies "
              f"train), an epoch of {RATE_SAMPLES} samples (the smoke data set's labels, random images of the "
              "model's size) after a warm-up one",
              f"train samples: {ROLLOUTS} expert episodes of each data set, scaled to its training split (a "
              "DAgger round's also by the episodes it and the rounds before add; its on-policy roll-outs are not in "
              "the estimate); "
              "early stopping may end a model sooner"]
    return lines
