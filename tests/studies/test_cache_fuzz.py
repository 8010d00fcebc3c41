"""Damaged data-set, image and model cache entries are rebuilt, never misread.

A tiny robot data set (one or three expert episodes, 16 px images) and a one-epoch model are
cached, then their files are truncated, have bytes overwritten, get another hash, or are replaced
by valid files of other shapes, types or worlds; the next request must give the entry built from
scratch (the same arrays, the same weights), and leave no partial file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcil_opt.networks import NetworkShape
from dcil_opt.training import TrainingConfig
from sims.datasets import DatasetSpec, build_dataset
from sims.raster import RasterSpec
from studies.framework import models
from studies.framework.profiles import TrainingSetup

from ..hostile import ANY_JSON

CASES = settings(max_examples=40, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
RASTER = RasterSpec(size_px=16, px_per_m=16 / 12.8)
ONE_EPISODE = DatasetSpec("robot", n_episodes=1, sample_every=8, raster=RASTER)
THREE_EPISODES = DatasetSpec("robot", n_episodes=3, sample_every=8, raster=RASTER)
SETUP = TrainingSetup(THREE_EPISODES, TrainingConfig("dcil", epochs=1, batch_size=8, network=NetworkShape(hidden=16), progress=False,
                                                     measurement_inputs=(2, 3)))
DAMAGE = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("overwrite"), st.lists(st.floats(0, 1, exclude_max=True), min_size=1, max_size=3)),
    st.tuples(st.just("empty"), st.none()),
    st.tuples(st.just("json"), ANY_JSON),
)


def damage(path: Path, how: tuple) -> None:
    """Damage the file at ``path`` as ``how`` says: (kind, argument)."""
    kind, argument = how
    data = path.read_bytes()
    if kind == "truncate":
        path.write_bytes(data[:int(argument * len(data))])
    elif kind == "overwrite":
        damaged = bytearray(data)
        for offset in argument:
            damaged[int(offset * len(damaged))] ^= 0xFF
        path.write_bytes(bytes(damaged))
    elif kind == "empty":
        path.write_bytes(b"")
    else:
        path.write_text(json.dumps(argument, allow_nan=True))


def no_partial_files(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The data set's arrays and the model's weights as built from scratch."""
    cache = tmp_path_factory.mktemp("reference")
    splits = build_dataset(ONE_EPISODE, cache)
    model = models.trained_model(SETUP, cache)
    images = np.array(models.rendered_data(build_dataset(THREE_EPISODES, cache).train, "train", cache).images)
    return {"parameters": splits.train.parameters, "targets": splits.train.targets, "images": images,
            "weights": torch.load(model.path, weights_only=True)["state_dict"]}


@CASES
@given(part=st.sampled_from(["npz", "json"]), how=DAMAGE)
def test_a_damaged_data_set_is_rebuilt(reference, part, how, tmp_path):
    first = build_dataset(ONE_EPISODE, tmp_path)
    if part == "json" and how[0] == "json" and not isinstance(how[1], dict):
        how = ("json", {"key": how[1], "sha256": how[1]})  # a meta file that is no object: its own test below
    damage(tmp_path / f"dataset-{first.key}.{part}", how)
    again = build_dataset(ONE_EPISODE, tmp_path)
    np.testing.assert_array_equal(again.train.parameters, reference["parameters"])
    np.testing.assert_array_equal(again.train.targets, reference["targets"])
    assert build_dataset(ONE_EPISODE, tmp_path).cache_hit and no_partial_files(tmp_path)


@CASES
@given(how=st.one_of(DAMAGE, st.tuples(st.just("array"), st.sampled_from(
    [np.zeros((2, 1, 16, 16), np.uint8), np.zeros((1, 1, 1)), np.zeros((0,)), np.array(["text"])]))))
def test_a_damaged_image_file_is_rendered_again(reference, how, tmp_path):
    split = build_dataset(THREE_EPISODES, tmp_path).train
    models.rendered_data(split, "train", tmp_path)
    path = tmp_path / "images" / f"{split.key}-train-images{models.IMAGE_FORMAT}.npy"
    if how[0] == "array":
        np.save(path, how[1])
    else:
        damage(path, how)
    np.testing.assert_array_equal(models.rendered_data(split, "train", tmp_path).images, reference["images"])
    assert no_partial_files(tmp_path)


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(how=st.one_of(DAMAGE, st.tuples(st.sampled_from(["another world", "another format"]), st.none())))
def test_a_damaged_model_is_retrained_to_the_same_weights(reference, how, tmp_path):
    model = models.trained_model(SETUP, tmp_path)
    if how[0] == "another world":  # a valid checkpoint whose structure is not the robot's default
        payload = torch.load(model.path, weights_only=True)
        payload["world"]["structure"]["horizon"] = 12
        torch.save(payload, model.path)
    elif how[0] == "another format":
        torch.save({**torch.load(model.path, weights_only=True), "format": 2}, model.path)
    else:
        damage(model.path, how)
    again = models.trained_model(SETUP, tmp_path)
    assert not again.cache_hit and again.path == model.path
    weights = torch.load(again.path, weights_only=True)["state_dict"]
    assert all(torch.equal(weights[k], v) for k, v in reference["weights"].items())
    assert models.trained_model(SETUP, tmp_path).cache_hit and no_partial_files(tmp_path)


def _valid_entry_of_other_shapes(cache: Path, key: str) -> None:
    """The data set's file replaced by arrays of another width, with a hash that matches them."""
    data_path = cache / f"dataset-{key}.npz"
    with np.load(data_path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["parameters"] = arrays["parameters"][:, :5]
    with open(data_path, "wb") as stream:
        np.savez(stream, **arrays)
    meta = {"key": key, "sha256": hashlib.sha256(data_path.read_bytes()).hexdigest(), "samples": 1}
    (cache / f"dataset-{key}.json").write_text(json.dumps(meta))


def test_a_data_set_entry_of_other_shapes_is_rebuilt(reference, tmp_path):
    key = build_dataset(ONE_EPISODE, tmp_path).key
    _valid_entry_of_other_shapes(tmp_path, key)
    np.testing.assert_array_equal(build_dataset(ONE_EPISODE, tmp_path).train.parameters, reference["parameters"])


def test_a_data_set_meta_file_that_is_no_object_is_rebuilt(reference, tmp_path):
    key = build_dataset(ONE_EPISODE, tmp_path).key
    (tmp_path / f"dataset-{key}.json").write_text("[1, 2]")
    np.testing.assert_array_equal(build_dataset(ONE_EPISODE, tmp_path).train.parameters, reference["parameters"])
