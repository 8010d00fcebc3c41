"""The zoo's canaries: every learned method of every default world, trained again at smoke size,
has the key and the weights that ``models/canaries.json`` recorded.

A failure here means the code now trains other weights under a key the zoo already holds models
of: bump the method's ``training_revision`` (dcil_opt/methods.py), which marks those models stale,
then record the canaries again (``python -m studies.zoo canaries --write``).
"""

from __future__ import annotations

import dataclasses

import pytest

from dcil_opt.methods import TRAINED_METHODS
from studies.zoo import DEFAULT_ZOO
from studies.zoo.canaries import platform_record, read_canaries, train_canary
from studies.zoo.slots import DEFAULT_STUDY_WORLDS

PLATFORM, CANARIES = read_canaries(DEFAULT_ZOO)


def test_every_default_world_and_learned_method_has_a_canary():
    assert sorted(CANARIES) == sorted(f"{w}/{m}" for w in DEFAULT_STUDY_WORLDS for m in TRAINED_METHODS)


@pytest.fixture(scope="module")
def canary_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("canaries")  # one data set per world, shared by its methods


@pytest.mark.parametrize("name", sorted(CANARIES))
def test_the_canary_trains_the_recorded_weights(name, canary_cache):
    world, method = name.split("/")
    trained = train_canary(world, method, canary_cache)
    problem = CANARIES[name].differences(trained, same_platform=PLATFORM == platform_record())
    assert problem is None, problem


def test_a_training_change_without_a_revision_bump_is_caught(canary_cache, monkeypatch):
    """How the canary fails: one more epoch's worth of learning rate, the key left alone."""
    import dcil_opt.training as training

    original = training.train

    def changed(world, config, *args, **kwargs):
        return original(world, dataclasses.replace(config, learning_rate=config.learning_rate * 1.5),
                        *args, **kwargs)

    monkeypatch.setattr("studies.framework.models.train", changed)
    trained = train_canary("robot", "il", canary_cache / "changed")
    problem = CANARIES["robot/il"].differences(trained, same_platform=True)
    assert problem is not None and "robot/il" in problem and "training_revision" in problem
    assert CANARIES["robot/il"].differences(trained, same_platform=False) is not None  # beyond the tolerance too


def test_each_platform_keeps_its_own_record(tmp_path, monkeypatch):
    """A platform without a record reads the first one's (compared by fingerprint); writing adds its
    own beside the others, which it then reads (compared digest by digest)."""
    import shutil

    import studies.zoo.canaries as canaries

    shutil.copy(canaries.canaries_path(DEFAULT_ZOO), tmp_path / "canaries.json")
    recorded = [record["platform"] for record in canaries._records(tmp_path / "canaries.json")]
    other = {"torch": "0.0", "cpu_capability": "NEON", "machine": "aarch64"}
    monkeypatch.setattr(canaries, "platform_record", lambda: other)
    platform, first = canaries.read_canaries(tmp_path)
    assert platform == recorded[0] and platform != other
    changed = {name: dataclasses.replace(canary, weights_sha256="0" * 64) for name, canary in first.items()}
    canaries.write_canaries(tmp_path, changed)
    assert [r["platform"] for r in canaries._records(tmp_path / "canaries.json")] == [*recorded, other]
    platform, mine = canaries.read_canaries(tmp_path)
    assert platform == other and mine == changed
    # Written again, the record is replaced where it stands: the first stays the first.
    monkeypatch.setattr(canaries, "platform_record", lambda: recorded[0])
    canaries.write_canaries(tmp_path, changed)
    assert [r["platform"] for r in canaries._records(tmp_path / "canaries.json")] == [*recorded, other]
    assert canaries.read_canaries(tmp_path) == (recorded[0], changed)
