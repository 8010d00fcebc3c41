"""Building the zoo in pieces: train each missing model's chain and publish its last model.

The chains run as tasks on an executor (one chain per worker, its stages one after another); the
expert data sets that several chains share are rolled out first, on the whole executor. A finished
chain's model is published into the zoo at once, with its manifest entry, by the worker that
trained it. The budget is checked before every stage: at the budget no new stage starts, a stage
in training finishes, and a chain stopped between stages keeps its finished stages in the cache
(on this machine), where the next build goes on from them. A stage that the zoo holds (the first
stage of a chain that a DAgger stage lengthens) is taken from there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from dcil_opt.checkpoints import checkpoint_provenance
from dcil_opt.methods import METHODS

from ..framework.episodes import learner_factory
from ..framework.executors import Executor
from ..framework.profiles import DaggerStage, TrainingSetup
from ..framework.models import (ModelSource, TrainedModel, chain_stages, prepare_training_data, stored_model,
                                trained_model)
from ..framework.results import plain
from .canaries import platform_record
from .slots import slot_setup
from .store import Zoo, ZooEntry, ZooIntegrityError, ZooSlot


@dataclass(frozen=True)
class ChainTask:
    """One slot's chain to train and publish (a picklable task for the executors)."""

    slot: ZooSlot
    cache: str
    zoo: str
    deadline: float  # time.time() after which no stage starts
    device: str = "cpu"
    progress: bool = False
    dagger: DaggerStage | None = None  # in place of the profile's (studies.zoo.slots.slot_setup)


@dataclass(frozen=True)
class ChainOutcome:
    slot: ZooSlot
    published: bool
    stages_done: int
    stages: int
    wall_s: float
    key: str = ""


def build_chain(task: ChainTask) -> ChainOutcome:
    """Train the chain of ``task.slot`` (each stage before the last from the cache or the zoo when it
    is there) and publish its last model; stops before a stage that would start after the deadline."""
    started = time.perf_counter()
    setup = slot_setup(task.slot, task.device, task.dagger)
    stages = chain_stages(setup)
    cache, zoo = Path(task.cache), Zoo(task.zoo)
    learner = learner_factory(cache, task.slot.world, task.zoo)
    models: list[TrainedModel] = []
    # The chain's time: this run's, plus the chain time of the latest stage found trained (its zoo
    # entry's, which covers the stages before it); unknown (None) for a stage in the cache that the
    # zoo does not hold, trained by a run that did not time it.
    earlier_wall: float | None = 0.0
    for index, (stage, _) in enumerate(stages):
        found = _earlier_stage(stage, cache, task.zoo) if index < len(stages) - 1 else stored_model(stage, cache, None)
        if found is None:
            if time.time() > task.deadline:
                return ChainOutcome(task.slot, False, len(models), len(stages), time.perf_counter() - started)
            prepare_training_data(stage.dataset, cache, task.progress, learner=learner)
            found = trained_model(stage, cache, task.progress, zoo=None)
        if found.source is not ModelSource.TRAINED:
            entry = zoo.entry(found.key)
            earlier_wall = entry.chain_wall_s if entry is not None and entry.sha256 == found.sha256 else None
        models.append(found)
    wall = time.perf_counter() - started
    entry = zoo_entry(task.slot, models[-1], [key for _, key in stages],
                      None if earlier_wall is None else earlier_wall + wall, task.dagger)
    # A chain trained beside the profile's (a DAgger stage in its place) replaces nothing.
    zoo.publish(models[-1].path, entry, replace_older=task.dagger is None)
    return ChainOutcome(task.slot, True, len(models), len(stages), wall, entry.key)


def _earlier_stage(stage: TrainingSetup, cache: Path, zoo: str) -> TrainedModel | None:
    """A stage before a chain's last, already trained: from the cache, else from the zoo; a zoo file
    whose hash is not its manifest's counts as missing here (the stage is trained again)."""
    try:
        return stored_model(stage, cache, zoo)
    except ZooIntegrityError:
        return stored_model(stage, cache, None)


def zoo_entry(slot: ZooSlot, model: TrainedModel, stages: Sequence[str], chain_wall_s: float | None,
              dagger: DaggerStage | None = None) -> ZooEntry:
    """The manifest entry of ``model`` (a chain's last stage, in the cache) for ``slot``, from the
    provenance its trainer stored in the checkpoint."""
    extra, log, weights = checkpoint_provenance(model.path)
    best = min(log, key=lambda row: row["val_loss"])
    setup = slot_setup(slot, dagger=dagger)
    training = {k: v for k, v in setup.training.as_record().items() if k != "progress"}
    return ZooEntry(
        key=model.key, slot=slot, file=slot.file_name(model.key), sha256=model.sha256,
        bytes=model.path.stat().st_size, method_revision=METHODS[slot.method].training_revision,
        dataset_key=extra["dataset_key"], training=plain(training), stages=tuple(stages),
        commit=extra.get("commit", "unknown"), training_wall_s=float(extra.get("training_wall_s", float("nan"))),
        training_cpu_s=float(extra.get("training_cpu_s", float("nan"))),
        chain_wall_s=None if chain_wall_s is None else round(chain_wall_s, 2),  # as training_wall_s, so never below it
        train_samples=int(extra["train_samples"]), validation_samples=int(extra["validation_samples"]),
        epochs_run=len(log), best_epoch=int(best["epoch"]), best_val_loss=float(best["val_loss"]),
        weights_sha256=weights, platform=None if chain_wall_s is None else platform_record())


def build(slots: Sequence[ZooSlot], cache: Path, zoo: Path, executor: Executor, budget_min: float | None,
          device: str = "cpu", progress: bool = False, dagger: DaggerStage | None = None) -> list[ChainOutcome]:
    """Train and publish ``slots``' models within ``budget_min`` minutes (None: no budget), with
    ``dagger`` in place of the profile's DAgger stage if given."""
    deadline = float("inf") if budget_min is None else time.time() + 60 * budget_min
    # The expert data sets first, each once, on the whole executor (the methods of a world and seed
    # share one; a DAgger round's data set extends its expert one).
    for spec in dict.fromkeys(chain_stages(slot_setup(s, device, dagger))[0][0].dataset for s in slots):
        if time.time() > deadline:
            break
        prepare_training_data(spec, cache, progress, executor, learner=learner_factory(cache, spec.world, zoo))
    tasks = [ChainTask(slot, str(cache), str(zoo), deadline, device, progress, dagger) for slot in slots]
    return executor.map(build_chain, tasks, "zoo chains")
