"""Profiles (docs/design.md §7): how big the data, images, networks and training runs are."""

from __future__ import annotations

from dataclasses import dataclass, replace

from dcil_opt.correction import CorrectionConfig
from dcil_opt.observation import ObservationSpec
from dcil_opt.training import TrainingConfig
from sims.datasets import DatasetSpec

from .worlds import study_world

PROFILES = ("smoke", "default", "paper")


@dataclass(frozen=True)
class TrainingSetup:
    dataset: DatasetSpec
    training: TrainingConfig


def training_setup(world: str, method: str, profile: str, seed: int = 0, device: str = "cpu") -> TrainingSetup:
    """Data set and training configuration of a world, method and profile (the sizes, loss and
    network are the world's suite's, ``studies.worlds``)."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; expected one of {PROFILES}")
    suite = study_world(world)
    sizes = suite.sizes[profile]
    dataset = DatasetSpec(world, n_episodes=sizes.episodes, seed=seed, sample_every=sizes.sample_every,
                          raster=suite.raster(sizes.image_px), **suite.dataset_fields(profile))
    batch_size = 16 if profile == "smoke" else 64  # smoke data sets hold a few dozen samples
    training = TrainingConfig(method, epochs=sizes.epochs, batch_size=batch_size, learning_rate=1e-3, seed=seed,
                              loss=suite.loss, correction=CorrectionConfig(step_size=suite.correction_step, n_steps=5),
                              device=device, **suite.network(profile))
    return TrainingSetup(dataset, training)


def observation_spec(setup: TrainingSetup) -> ObservationSpec:
    """What a model trained on ``setup`` observes: its data set's raster and the measurement entries
    its network sees. Stored in the checkpoint; planners and the simulator take it from there."""
    raster = setup.dataset.raster_spec
    world = study_world(setup.dataset.world).sim.structure()
    return world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0],
                                  setup.training.measurement_inputs)


def with_norm(setup: TrainingSetup, norm: str) -> TrainingSetup:
    """The same setup with the soft loss' norm replaced (the loss ablation)."""
    return replace(setup, training=replace(setup.training, loss=replace(setup.training.loss, norm=norm)))
