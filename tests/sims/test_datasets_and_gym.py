"""Data sets (content hash, cache hits, corruption, splits) and the gymnasium wrappers."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sims
from dcil_opt import WORLDS
from sims.datasets import DatasetSpec, build_dataset, split_episodes
from sims.driving_suite import DrivingDataEpisodes
from sims.town import TOWN_FAMILIES
from studies.framework.profiles import training_setup

SMOKE = {"robot": DatasetSpec("robot", n_episodes=4, seed=1, sample_every=3),
         "driving": DatasetSpec("driving", n_episodes=3, seed=1, sample_every=3,
                                episode_config=DrivingDataEpisodes(route_length_m=60.0))}


@pytest.mark.parametrize("world", WORLDS)
def test_smoke_build_then_cache_hit(tmp_path, world):
    spec = SMOKE.get(world) or dataclasses.replace(training_setup(world, "dcil", "smoke").dataset, seed=1)
    first = build_dataset(spec, tmp_path)  # build times are benchmarked, not asserted (README)
    assert not first.cache_hit
    second = build_dataset(spec, tmp_path)
    assert second.cache_hit and second.key == first.key
    np.testing.assert_array_equal(second.train.targets, first.train.targets)
    nlp = WORLDS[world]().nlp()
    train = first.train
    assert train.targets.shape[1] == nlp.n_y and train.parameters.shape[1] == nlp.n_p
    # y_GT starts at the sample's measured state and follows the expert every planner dt.
    states, _ = nlp.variables.split(train.targets)
    np.testing.assert_allclose(states[:, 0], train.parameters[:, nlp.parameters.slice("initial_state")])
    assert np.all(np.hypot(*np.diff(states[..., :2], axis=1).transpose(2, 0, 1)) < 10.0 * nlp.dt)
    image = train.image(0)
    size = spec.raster_spec.size_px
    assert image.shape == (WORLDS[world].image_channels, size, size) and image.dtype == np.uint8
    splits = [set(first.train.episodes), set(first.validation.episodes), set(first.test.episodes)]
    assert not (splits[0] & splits[1]) and not (splits[0] & splits[2]) and not (splits[1] & splits[2])


def test_a_corrupted_cache_file_is_detected_and_rebuilt(tmp_path):
    spec = SMOKE["robot"]
    first = build_dataset(spec, tmp_path)
    data_file = tmp_path / f"dataset-{first.key}.npz"
    data_file.write_bytes(data_file.read_bytes()[:100])  # truncated, as after a crash
    rebuilt = build_dataset(spec, tmp_path)
    assert not rebuilt.cache_hit
    np.testing.assert_array_equal(rebuilt.train.targets, first.train.targets)
    assert build_dataset(spec, tmp_path).cache_hit


def test_the_key_changes_with_anything_that_makes_the_data():
    base = SMOKE["robot"]
    assert DatasetSpec("robot", n_episodes=4, seed=1, sample_every=3).key() == base.key()
    assert DatasetSpec("robot", n_episodes=4, seed=2, sample_every=3).key() != base.key()
    assert DatasetSpec("robot", n_episodes=5, seed=1, sample_every=3).key() != base.key()


def test_the_driving_key_covers_the_town_family_layout(monkeypatch):
    # The spec only names its town family: a change to the family's parameters must not reuse old data.
    spec = DatasetSpec("driving", n_episodes=3)
    before = spec.key()
    curved = dataclasses.replace(TOWN_FAMILIES["train"], curve_amplitude_m=(0.0, 6.0))
    monkeypatch.setitem(TOWN_FAMILIES, "train", curved)
    assert spec.key() != before


def test_the_curved_training_family_bulges_its_roads_as_the_test_family_does():
    from sims.town import generate_town

    def bulge(family: str) -> float:  # the largest offset of a road's middle from its chord (m)
        offsets = []
        for road in generate_town(family, 0).roads.values():
            chord = (road[-1] - road[0]) / np.hypot(*(road[-1] - road[0]))
            offsets.append(np.max(np.abs(chord[0] * (road[:, 1] - road[0, 1]) - chord[1] * (road[:, 0] - road[0, 0]))))
        return float(max(offsets))

    assert bulge("train") < 1e-6 and 1.0 < bulge("train_curved") <= 6.0 + 1e-6
    curved = DrivingDataEpisodes(town_family="train_curved")
    assert DatasetSpec("driving", n_episodes=3, episode_config=curved).key() != DatasetSpec("driving", n_episodes=3).key()


def test_the_driving_key_covers_the_drivers_revision(monkeypatch):
    import sims.driving_suite

    spec = DatasetSpec("driving", n_episodes=3)
    before, robot = spec.key(), SMOKE["robot"].key()
    monkeypatch.setattr(sims.driving_suite, "DRIVER_REVISION", 1)
    assert spec.key() != before and SMOKE["robot"].key() == robot


def test_split_is_83_8_8_by_episode():
    train, validation, test = split_episodes(np.repeat(np.arange(120), 5), seed=0)
    assert (len(train), len(validation), len(test)) == (100, 10, 10)
    assert len(set(train) | set(validation) | set(test)) == 120


def test_dataset_spec_rejects_bad_input():
    with pytest.raises(ValueError, match="world"):
        DatasetSpec("moon", n_episodes=2)
    with pytest.raises(ValueError, match="n_episodes"):
        DatasetSpec("robot", n_episodes=0)


@pytest.mark.parametrize("env_id", sorted(sims.ENVIRONMENT_IDS))
def test_gymnasium_checker_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    observation, info = env.reset(seed=7)
    again, _ = gym.make(env_id).reset(seed=7)
    np.testing.assert_array_equal(observation["measurement"], again["measurement"])  # seeded
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(observation) and np.isfinite(reward)
