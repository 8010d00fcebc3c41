"""Training data in the model cache: uint8 images, memory-mapped, rendered in chunks, scaled as before;
episodes and image chunks on an executor."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import DrivingWorld, RobotWorld
from dcil_opt.policy import normalisation_from
from dcil_opt.training import TrainingData, _tensors
from sims.datasets import Dataset, DatasetSpec, build_dataset
from sims.driving_suite import DrivingDataEpisodes
from sims.raster import RasterSpec, occupancy_raster
from studies.framework import models
from studies.framework.executors import Executor

SPECS = {
    "robot": DatasetSpec("robot", n_episodes=3, sample_every=4, raster=RasterSpec(size_px=24, px_per_m=24 / 12.8)),
    "driving": DatasetSpec("driving", n_episodes=3, sample_every=8, episode_config=DrivingDataEpisodes(route_length_m=60.0),
                           raster=RasterSpec(size_px=32, px_per_m=32 / 38.4, ego_row=32 * (1 - 40 / 192))),
}


@pytest.fixture(scope="module")
def splits(tmp_path_factory):
    cache = tmp_path_factory.mktemp("data")
    return {world: build_dataset(spec, cache) for world, spec in SPECS.items()}


@pytest.mark.parametrize("world", sorted(SPECS))
def test_images_are_stored_as_uint8_memory_mapped_and_read_back_without_rendering(world, splits, tmp_path,
                                                                                  monkeypatch):
    split = splits[world].train
    per_sample = int(np.prod(split.image_shape))
    monkeypatch.setattr(models, "RENDER_CHUNK_BYTES", 3 * per_sample + 1)  # several chunks of 3
    data = models.rendered_data(split, "train", tmp_path)
    images = data.images
    assert isinstance(images, np.memmap) and not images.flags.writeable
    assert images.dtype == np.uint8 and images.shape == (len(split), *split.image_shape) and len(split) > 3
    np.testing.assert_array_equal(images, np.stack([split.image(i) for i in range(len(split))]))
    assert sorted(path.name for path in (tmp_path / "images").iterdir()) == [
        f"{split.key}-train-images2.npy", f"{split.key}-train-images2.npy.sha256"]  # the images and their digest
    monkeypatch.setattr(Dataset, "image", lambda self, index: pytest.fail("rendered again"))
    np.testing.assert_array_equal(models.rendered_data(split, "train", tmp_path).images, images)


def test_a_damaged_image_file_is_rendered_again(splits, tmp_path):
    split = splits["robot"].train
    first = np.array(models.rendered_data(split, "train", tmp_path).images)
    path = tmp_path / "images" / f"{split.key}-train-images2.npy"
    path.write_bytes(path.read_bytes()[:-100])  # a partial file
    np.testing.assert_array_equal(models.rendered_data(split, "train", tmp_path).images, first)


def test_the_robot_network_sees_the_values_of_float_occupancy_and_the_driving_network_of_rgb(splits, tmp_path):
    robot = models.rendered_data(splits["robot"].train, "train", tmp_path)
    split = splits["robot"].train
    nlp = RobotWorld().nlp()
    state = nlp.parameters.slice("initial_state")
    floats = np.stack([occupancy_raster(split.episode_scene(e)["obstacles"], split.parameters[i, state],
                                        split.spec.raster_spec)
                       for i, e in enumerate(split.episodes)])
    np.testing.assert_array_equal(robot.images, floats)  # 0/1 either way
    float_data = TrainingData(floats, robot.measurements, robot.parameters, robot.targets)
    as_float = normalisation_from(nlp, "dcil", floats, robot.measurements, robot.targets, robot.parameters)
    as_uint8 = normalisation_from(nlp, "dcil", robot.images, robot.measurements, robot.targets, robot.parameters)
    assert float(as_uint8["image_scale"]) == float(as_float["image_scale"]) == 1.0
    index = np.array([2, 0, 1])
    batch, float_batch = _tensors(robot, index, "cpu")[0], _tensors(float_data, index, "cpu")[0]
    assert batch.dtype == float_batch.dtype and bool((batch == float_batch).all())
    driving = models.rendered_data(splits["driving"].train, "train", tmp_path)
    scale = normalisation_from(DrivingWorld().nlp(), "dcil", driving.images, driving.measurements, driving.targets,
                               driving.parameters)["image_scale"]
    assert float(scale) == 255.0 and driving.images.max() > 1


@pytest.mark.slow
def test_episodes_and_image_chunks_on_a_process_pool_give_the_serial_data(splits, tmp_path, monkeypatch):
    spec = SPECS["robot"]
    serial = splits["robot"]
    monkeypatch.setattr(models, "PARALLEL_RENDER_MIN", 1)  # render even this small split on the pool
    with Executor("process", workers=2, progress=False) as executor:
        parallel = models.prepare_training_data(spec, tmp_path, executor=executor)
    for name in ("train", "validation", "test"):
        a, b = getattr(serial, name), getattr(parallel, name)
        for field in ("parameters", "measurements", "targets", "episodes"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    # The chunks written by the workers: the serial rendering, image for image.
    images = models.rendered_data(parallel.train, "train", tmp_path).images
    np.testing.assert_array_equal(images, np.stack([serial.train.image(i) for i in range(len(serial.train))]))


def test_a_methods_training_revision_keys_its_models_and_only_its_own(monkeypatch):
    import dataclasses

    from dcil_opt import methods
    from studies.framework.models import model_key
    from studies.framework.profiles import training_setup

    setups = {m: training_setup("driving", m, "smoke") for m in ("il", "sl", "dcil")}
    before = {m: model_key(s.dataset.key(), s.training) for m, s in setups.items()}
    assert methods.METHODS["il"].training_revision >= 1  # IL regresses the speed since revision 1
    monkeypatch.setitem(methods.METHODS, "sl", dataclasses.replace(methods.METHODS["sl"], training_revision=1))
    after = {m: model_key(s.dataset.key(), s.training) for m, s in setups.items()}
    assert after["sl"] != before["sl"] and after["il"] == before["il"] and after["dcil"] == before["dcil"]


def test_the_control_weights_key_a_model_only_when_set():
    import dataclasses

    from studies.framework.profiles import training_setup

    setup = training_setup("driving", "dcil", "default", 0)
    assert setup.training.loss.control_weights == (1.0, 250.0)  # the driving world's
    unweighted = dataclasses.replace(setup.training, loss=dataclasses.replace(setup.training.loss, control_weights=None))
    # Without weights the key is the one of a configuration without the field: pinned at the
    # driving world's stop-line revision 1 (before the field existed: 497d7218c491851bfd3a at
    # revision 0, whose models stayed valid when it came).
    assert models.model_key(setup.dataset.key(), unweighted) == "21d219b6fb388494c114"
    assert models.model_key(setup.dataset.key(), setup.training) != "21d219b6fb388494c114"


def test_the_worlds_own_episode_configurations_kept_every_cached_key():
    """The robot's and the driving world's data sets (and so their models) kept the cache keys
    they had when their episode fields were DatasetSpec's own (pinned from then); a parking data
    set is keyed by its lots' configuration."""
    import dataclasses

    from sims.datasets import DatasetSpec
    from sims.parking import ParkingEpisodeConfig
    from studies.framework.profiles import training_setup

    pinned = {("robot", "default", "dcil", 0): ("34d3b097bd23a99b9b2b", "8e3f7573b1a95137760e"),
              ("driving", "default", "dcil", 0): ("8a0e1dd87cf128dde3ed", "4f5242acd4877c91f581"),
              ("robot", "smoke", "il", 1): ("5901d501f6828b5d3b63", None),
              ("driving", "smoke", "sl", 2): ("c410a03f442c59be1b3a", None)}
    for (world, profile, method, seed), (data_key, model) in pinned.items():
        setup = training_setup(world, method, profile, seed)
        assert setup.dataset.key() == data_key
        assert model is None or models.model_key(data_key, setup.training) == model
    lots = DatasetSpec("parking", n_episodes=2)
    wider = dataclasses.replace(lots, episode_config=ParkingEpisodeConfig(start_lateral=4.0))
    assert wider.key() != lots.key() and wider.episode_config != lots.episode_config
