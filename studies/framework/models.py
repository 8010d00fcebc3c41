"""Trained models, cached by a hash of everything that determines them and shared by studies.

The key covers the data set (its own content key), the training configuration (method, loss and
its norm, correction, network, epochs, seed, device) and the checkpoint format, so a second study
that needs the same model loads the first one's. A model the cache lacks is looked up by its key
in the model zoo (``models/``, :mod:`studies.zoo`) before it is trained. Checkpoints are written
atomically; one that no longer loads is retrained. Two processes on one cache build each data set,
image file and model once (a lock per entry; the second waits and then loads it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from dataclasses import dataclass
from enum import Enum
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from dcil_opt import WORLDS, World
from dcil_opt.atomic import atomic_path, file_lock, file_sha256, write_atomic
from dcil_opt.checkpoints import checkpoint_weights_digest
from dcil_opt.methods import METHODS
from dcil_opt.policy import Policy
from dcil_opt.training import CHECKPOINT_FORMAT, TrainingConfig, TrainingData, load_checkpoint, save_checkpoint, train
from sims.datasets import Dataset, DatasetSpec, DatasetSplits, LearnerFactory, build_dataset, cached_split

from ..zoo import DEFAULT_ZOO, Zoo
from .executors import Executor
from .profiles import TrainingSetup, observation_spec
from .results import git_commit

# 2: trained on uint8 images (memory-mapped); no model trained on the float32 image files is reused.
MODEL_FORMAT = 2
IMAGE_FORMAT = 2  # in the image files' names: 2 is uint8 (1 was float32 for the robot)
RENDER_CHUNK_BYTES = 32 * 2**20  # images rendered per chunk: at most this many bytes of them in RAM
# Smaller splits render here even with an executor: starting a worker pool takes seconds, about
# what rendering this many images (~0.5 ms each) takes.
PARALLEL_RENDER_MIN = 5000
DEFAULT_CACHE = Path(os.environ.get("DCIL_OPT_CACHE", ".dcil-cache"))  # shared by every study and studies.tools.train


def world_of(name: str) -> World:
    """The NLP structure of world ``name`` (``dcil_opt.WORLDS``)."""
    if name not in WORLDS:
        raise ValueError(f"world: unknown world {name!r}; expected one of {', '.join(WORLDS)}")
    return WORLDS[name]()


def model_key(dataset_key: str, training: TrainingConfig) -> str:
    """The cache key of the model ``training`` makes from the data set ``dataset_key``."""
    config = {k: v for k, v in training.as_record().items() if k != "progress"}
    if training.loss.control_weights is None:  # added later: the models trained before keep their keys
        del config["loss"]["control_weights"]
    content = {"dataset": dataset_key, "training": config, "checkpoint": CHECKPOINT_FORMAT, "format": MODEL_FORMAT}
    revision = METHODS[training.method].training_revision
    if revision:  # only from the first revision on, so the other methods' models stay valid
        content["method_revision"] = revision
    text = json.dumps(content, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def model_path(cache: str | Path, method: str, key: str) -> Path:
    """Where the cache keeps ``method``'s model of cache key ``key``."""
    return Path(cache) / "models" / f"{method}-{key}.pt"


class ModelSource(str, Enum):
    """Where a study's model came from."""

    CACHE = "cache"  # this machine's cache (trained here before, or by another study)
    ZOO = "zoo"  # the repository's model zoo (models/, studies.zoo)
    TRAINED = "trained"  # trained now, into the cache
    DRY_RUN = "dry-run"  # not trained: a dry run's placeholder


@dataclass(frozen=True)
class TrainedModel:
    """A trained model: its file, key and training log, where it came from, its file's SHA-256 and
    the SHA-256 of its weights alone (two trainings of one key differ in the first, whose log holds
    wall times, and agree in the second)."""

    path: Path
    key: str
    method: str
    log: tuple[dict[str, float], ...]
    source: ModelSource
    sha256: str = ""
    weights_sha256: str = ""

    @property
    def cache_hit(self) -> bool:
        """Loaded (from the cache or the zoo), not trained now."""
        return self.source in (ModelSource.CACHE, ModelSource.ZOO)

    def record(self) -> dict[str, str]:
        """What results.json keeps of the model: its key, source, file and the two SHA-256s."""
        return {"key": self.key, "source": self.source.value, "path": str(self.path), "sha256": self.sha256,
                "weights_sha256": self.weights_sha256}

    def describe(self) -> str:
        """One line for a study's log: where the model came from."""
        return f"{self.source.value} {self.path} (sha256 {self.sha256[:12]})"


@dataclass(frozen=True)
class TrainingJob:
    """One model to train (a picklable task for the executors); ``zoo`` None ignores the zoo."""

    setup: TrainingSetup
    cache: str
    zoo: str | None = str(DEFAULT_ZOO)


def prepare_training_data(spec: DatasetSpec, cache: Path, progress: bool = False,
                          executor: Executor | None = None, learner: LearnerFactory | None = None) -> DatasetSplits:
    """Build (or load) the data set and render (or load) its training and validation images, so
    that training jobs running in parallel find everything in the cache. With ``executor``, the
    expert episodes and the image chunks run on it; the data are the same as without. ``learner``
    builds the driver of the spec's on-policy episodes (``studies.framework.episodes.learner_factory``)."""
    description = f"{spec.world} expert episodes"
    if executor is None:
        bar = tqdm(total=spec.total_episodes, desc=description, disable=not progress, leave=False)
        splits = build_dataset(spec, cache, lambda done, total: bar.update(done - bar.n), learner=learner)
        bar.close()
    else:
        splits = build_dataset(spec, cache, map_episodes=lambda run, episodes: executor.map(run, episodes, description),
                               learner=learner)
    for split, name in ((splits.train, "train"), (splits.validation, "validation")):
        rendered_data(split, name, Path(cache), progress, executor)
    return splits


def rendered_data(dataset: Dataset, split: str, cache: Path, progress: bool = False,
                  executor: Executor | None = None) -> TrainingData:
    """A split as training arrays. Its images are rendered once into the cache, one uint8 ``.npy``
    per split (occupancy 0/1, BEV RGB 0-255), and memory-mapped read-only from there: training
    reads a batch (and makes it float32) only when the network takes it, so the process holds the
    pages in use rather than the split. With ``executor``, a large split renders in chunks on it
    (the data set must be in ``cache``, where the workers read it)."""
    path = Path(cache) / "images" / f"{dataset.key}-{split}-images{IMAGE_FORMAT}.npy"
    images = _stored_images(path, dataset)
    if images is None:
        with file_lock(Path(cache) / "locks" / f"{path.name}.lock"):  # rendered once by two studies at once
            images = _stored_images(path, dataset)
            if images is None:
                _render_images(dataset, path, Path(cache), f"render {split}", progress, executor)
                images = np.load(path, mmap_mode="r")
    return TrainingData(images, dataset.measurements, dataset.parameters, dataset.targets)


def _stored_images(path: Path, dataset: Dataset) -> np.ndarray | None:
    """The memory-mapped images of ``dataset`` at ``path``; None when missing or not of this split
    (damaged, partial, another shape or type, or content that is not what its digest file says)."""
    try:
        if _digest_path(path).read_text().strip() != file_sha256(path):
            return None  # changed since it was rendered (or rendered before digests were kept)
        images = np.load(path, mmap_mode="r")
    except (OSError, ValueError, EOFError, UnicodeDecodeError):
        return None
    if images.dtype != np.uint8 or images.shape != (len(dataset), *dataset.image_shape):
        return None
    return images


def _digest_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


@dataclass(frozen=True)
class RenderChunk:
    """Images ``start:stop`` of the split of ``episodes`` of a cached data set, written into the
    image file being made at ``path`` (a picklable task for the executors)."""

    spec: DatasetSpec
    cache: str
    episodes: tuple[int, ...]
    path: str
    start: int
    stop: int


def render_chunk(task: RenderChunk) -> None:
    """Render a chunk in a worker: the split is rebuilt from the cache, the images written in place."""
    _write_chunk(cached_split(task.spec, task.cache, task.episodes), task.path, task.start, task.stop)


def _write_chunk(dataset: Dataset, path: str, start: int, stop: int) -> None:
    stored = np.lib.format.open_memmap(path, mode="r+")
    stored[start:stop] = np.stack([dataset.image(i) for i in range(start, stop)])
    stored.flush()
    del stored  # unmapped before the file is renamed


def _render_images(dataset: Dataset, path: Path, cache: Path, description: str, progress: bool,
                   executor: Executor | None) -> None:
    """Render every image of ``dataset`` into ``path`` atomically, chunk by chunk straight into the
    file (a memory-mapped ``.npy``), so no more than a chunk of images is ever in RAM; then write
    its digest beside it (an image file without its digest is rendered again)."""
    shape = (len(dataset), *dataset.image_shape)
    chunk = max(1, RENDER_CHUNK_BYTES // int(np.prod(shape[1:])))
    parallel = (executor is not None and executor.kind != "serial" and executor.workers > 1
                and len(dataset) >= PARALLEL_RENDER_MIN)
    if parallel:  # a few chunks per worker, to balance them
        chunk = min(chunk, max(1, -(-len(dataset) // (4 * executor.workers))))
    starts = range(0, len(dataset), chunk)
    with atomic_path(path) as temporary:
        # The file sized and its header written (the map is closed at once); chunks go in in place.
        np.lib.format.open_memmap(temporary, mode="w+", dtype=np.uint8, shape=shape).flush()
        if parallel:
            episodes = tuple(np.unique(dataset.episodes).tolist())
            tasks = [RenderChunk(dataset.spec, str(cache), episodes, temporary, start, min(start + chunk, len(dataset)))
                     for start in starts]
            executor.map(render_chunk, tasks, description)
        else:
            bar = tqdm(total=len(dataset), desc=description, disable=not progress, leave=False)
            for start in starts:
                _write_chunk(dataset, temporary, start, min(start + chunk, len(dataset)))
                bar.update(min(chunk, len(dataset) - start))
            bar.close()
    write_atomic(_digest_path(path), file_sha256(path) + "\n")


def train_job(job: TrainingJob) -> TrainedModel:
    return trained_model(job.setup, Path(job.cache), zoo=job.zoo)


def chain_stages(setup: TrainingSetup) -> list[tuple[TrainingSetup, str]]:
    """Every stage of ``setup``'s chain with its model key: the first stage, then each DAgger
    round, whose data set names the keys of the models before it. Nothing is built or trained: the
    keys follow from the specs alone, so a chain's last model can be looked up before any stage."""
    first = setup.first_stage
    stages = [(first, model_key(first.dataset.key(), first.training))]
    for _ in range(setup.dagger_rounds):
        stage = setup.dagger_round([key for _, key in stages])
        stages.append((stage, model_key(stage.dataset.key(), stage.training)))
    return stages


def stored_model(setup: TrainingSetup, cache: str | Path, zoo: str | Path | None = DEFAULT_ZOO) -> TrainedModel | None:
    """The model of ``setup`` (one stage) if it is already trained (:func:`stored_checkpoint`)."""
    return stored_checkpoint(model_key(setup.dataset.key(), setup.training), setup.training.method,
                             setup.dataset.world, cache, zoo)


def stored_checkpoint(key: str, method: str, world_name: str, cache: str | Path,
                      zoo: str | Path | None = DEFAULT_ZOO) -> TrainedModel | None:
    """The ``method`` model of key ``key`` in ``world_name`` if it is already trained: from the
    cache, else from the zoo at ``zoo`` (None: the zoo is not looked in), else None. Builds no data.
    A cached checkpoint that does not load counts as missing (it is retrained); a zoo file whose
    hash is not its manifest's raises :class:`~studies.zoo.ZooIntegrityError` and is never loaded."""
    world = world_of(world_name)
    path = model_path(cache, method, key)
    if path.exists():
        try:
            _, _, log = load_checkpoint(path, world)
            return TrainedModel(path, key, method, tuple(log), ModelSource.CACHE, file_sha256(path),
                                checkpoint_weights_digest(path))
        except ValueError:
            pass  # damaged: retrained
    entry = None if zoo is None else Zoo(zoo).entry(key)
    if entry is None:
        return None
    path = Zoo(zoo).verified_path(entry)
    _, _, log = load_checkpoint(path, world)
    return TrainedModel(path, key, method, tuple(log), ModelSource.ZOO, entry.sha256, entry.weights_sha256)


def trained_model(setup: TrainingSetup, cache: Path, progress: bool = False,
                  zoo: str | Path | None = DEFAULT_ZOO) -> TrainedModel:
    """The model of ``setup``: from the cache, else the zoo (:func:`stored_model`), else trained
    now and stored in the cache. Two processes on one cache train it once: the second waits for
    the first's lock and then loads its model."""
    cache = Path(cache)
    found = stored_model(setup, cache, zoo)
    if found is not None:
        return found
    key = model_key(setup.dataset.key(), setup.training)
    with file_lock(cache / "locks" / f"model-{key}.lock"):
        found = stored_model(setup, cache, zoo)
        return found if found is not None else _train_into_cache(setup, cache, key, progress)


def _train_into_cache(setup: TrainingSetup, cache: Path, key: str, progress: bool) -> TrainedModel:
    splits = build_dataset(setup.dataset, cache)
    path = model_path(cache, setup.training.method, key)
    world = world_of(setup.dataset.world)
    if len(splits.train) < 2 or len(splits.validation) < 1:
        raise ValueError(f"profile: data set {splits.key} is too small to train on")
    # One thread whatever the executor, even with cores to spare: the same seed then gives the same
    # weights in a worker process as in this one. Two intra-op threads would not: they sum the conv
    # weight and bias gradients and BatchNorm1d's statistics in another order (measured for LeNet
    # and ResNet: after two smoke epochs the weights differ by up to 1e-2), and results.json would
    # depend on how many jobs were left.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        training = dataclasses.replace(setup.training, progress=progress)
        train_data = rendered_data(splits.train, "train", cache)
        validation_data = rendered_data(splits.validation, "validation", cache)
        wall, cpu = time.perf_counter(), time.process_time()  # this process trains one model at a time
        policy, log = train(world, training, train_data, validation_data)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        torch.set_num_threads(threads)
    # The provenance the model zoo's manifest records (studies.zoo); not part of the key.
    provenance = {"dataset_key": splits.key, "model_key": key, "commit": git_commit(),
                  "training_wall_s": round(wall, 2), "training_cpu_s": round(cpu, 2),
                  "train_samples": len(splits.train), "validation_samples": len(splits.validation)}
    save_checkpoint(path, policy, world, log, provenance, observation=observation_spec(setup))
    return TrainedModel(path, key, setup.training.method, tuple(log), ModelSource.TRAINED, file_sha256(path),
                        checkpoint_weights_digest(path))


@lru_cache(maxsize=32)
def load_policy(path: str) -> Policy:
    """A cached model's policy, loaded once per process (workers load from the cache by path)."""
    policy, _, _ = load_checkpoint(path)
    return policy
