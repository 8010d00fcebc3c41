"""Parameter features: what a network may read from p itself (the driving lane ahead, the stop line)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dcil_opt import DrivingWorld, RobotWorld
from dcil_opt.ops import NUMPY, TORCH
from dcil_opt.training import TrainingConfig, load_checkpoint, save_checkpoint, train
from dcil_opt.worlds.driving import FEATURE_LENGTH_SCALE_M, STOP_LINE_REACH_M

from studies.framework.profiles import observation_spec, training_setup

from ..conftest import straight_lane
from ..learned_fixtures import smoke_data


def _rotated(points: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return points @ rotation.T + shift


def test_the_lane_centre_and_the_stop_line_read_in_the_ego_frame_on_every_backend():
    """A lane along +x, seen from a car 1 m right of its centre, and both rotated and shifted
    together: the features are the same, and NumPy and torch agree."""
    world = DrivingWorld()
    left, right = straight_lane(x_from=-5.0, x_to=45.0, n_points=world.n_segments + 1)
    stop = np.array([[20.0, -5.0], [20.0, 5.0]])  # pointing to +y: the permitted side (x < 20) is on its left
    angle, shift = 0.7, np.array([30.0, -12.0])
    state = np.array([*_rotated(np.array([[0.0, -1.0]]), angle, shift)[0], angle, 6.0])
    instance = world.instance(state, _rotated(left, angle, shift), _rotated(right, angle, shift),
                              _rotated(stop, angle, shift))
    p = instance.parameter_vector
    features = world.parameter_features(world.nlp().parameters.unpack(p), NUMPY) * FEATURE_LENGTH_SCALE_M
    n = world.n_segments + 1
    np.testing.assert_allclose(features[:n], np.linspace(-5.0, 45.0, n), atol=1e-9)  # forward
    np.testing.assert_allclose(features[n:2 * n], 1.0, atol=1e-9)  # the centre is 1 m to the left
    assert features[-1] == pytest.approx(20.0)
    assert len(world.parameter_feature_names()) == features.shape[-1] == 2 * n + 1
    batched = world.parameter_features(world.nlp().parameters.unpack(torch.as_tensor(p)[None]), TORCH)
    np.testing.assert_allclose(batched.numpy()[0] * FEATURE_LENGTH_SCALE_M, features, atol=1e-12)
    # Without a light to stop at, p holds the far line, which reads as the reach.
    free = world.instance(state, _rotated(left, angle, shift), _rotated(right, angle, shift))
    far = world.parameter_features(world.nlp().parameters.unpack(free.parameter_vector), NUMPY)[-1]
    assert far * FEATURE_LENGTH_SCALE_M == pytest.approx(STOP_LINE_REACH_M)


def test_a_world_without_parameter_features_refuses_them_naming_the_field():
    train_data, _, _ = smoke_data("robot")
    with pytest.raises(ValueError, match="TrainingConfig.parameter_features"):
        TrainingConfig("dcil", parameter_features=True).policy_config(RobotWorld(), train_data)


def test_a_policy_with_parameter_features_reads_p_and_keeps_them_through_its_checkpoint(tmp_path):
    setup = training_setup("driving", "sl", "smoke")
    config = dataclasses.replace(setup.training, epochs=1, progress=False, parameter_features=True)
    train_data, validation, _ = smoke_data("driving")
    world = DrivingWorld()
    policy, log = train(world, config, train_data, validation)
    n_seen = len(config.measurement_inputs or range(train_data.measurements.shape[1]))
    assert policy.config.network.measurement_size == n_seen + len(world.parameter_feature_names())
    policy.eval()
    image = torch.as_tensor(train_data.images[:4])
    measurement = torch.as_tensor(train_data.measurements[:4], dtype=torch.float32)
    p = torch.as_tensor(train_data.parameters[:4])
    shifted = p.clone()
    shifted[:, world.nlp().parameters.slice("lane_left")] += 1.5  # the lane moves 1.5 m in x and y
    shifted[:, world.nlp().parameters.slice("lane_right")] += 1.5
    with torch.no_grad():
        reference = policy.raw_output(image, measurement, p)
        assert not torch.allclose(policy.raw_output(image, measurement, shifted), reference)
    save_checkpoint(tmp_path / "sl.pt", policy, world, log, observation=observation_spec(setup))
    loaded, _, _ = load_checkpoint(tmp_path / "sl.pt", world)
    loaded.eval()
    assert loaded.config.parameter_features
    with torch.no_grad():
        assert torch.equal(loaded.raw_output(image, measurement, p), reference)
