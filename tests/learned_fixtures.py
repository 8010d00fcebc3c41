"""Small trained models shared by the learned-planner tests (built once per test session)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
import tempfile

from dcil_opt import WORLDS
from dcil_opt.training import TrainingConfig, train
from sims.datasets import build_dataset
from studies.framework.models import rendered_data
from studies.framework.profiles import observation_spec, training_setup

CACHE = Path(tempfile.mkdtemp(prefix="dcil-test-cache-"))


@lru_cache(maxsize=None)
def smoke_data(world: str):
    """(train, validation, test) TrainingData of the smoke profile."""
    setup = training_setup(world, "dcil", "smoke", seed=0)
    splits = build_dataset(setup.dataset, CACHE)
    return tuple(rendered_data(split, name, CACHE)
                 for split, name in ((splits.train, "train"), (splits.validation, "val"), (splits.test, "test")))


@lru_cache(maxsize=None)
def trained(world: str, method: str, epochs: int = 4, seed: int = 0):
    """(policy, log) of ``method`` trained on the smoke data."""
    setup = training_setup(world, method, "smoke", seed=seed)
    config = TrainingConfig(**{**setup.training.__dict__, "epochs": epochs, "progress": False})
    train_data, validation, _ = smoke_data(world)
    policy, log = train(WORLDS[world](), config, train_data, validation)
    policy.attach_observation(observation_spec(setup))
    return policy, log
