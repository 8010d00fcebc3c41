"""Instance JSON (DESIGN §10): parsing, defaults, validation naming the field, round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcil_opt import DrivingWorld, InstanceError, RobotWorld, instance_to_json, load_instance, parse_instance

ROBOT = {"world": "robot", "horizon": 10, "dt": 0.3, "state": [0.0, 0.0, 0.0],
         "previous_control": [0.0, 0.0], "obstacles": [[3.0, 0.5, 1.0]], "goal": [8.0, 0.0]}
DRIVING = {"world": "driving", "state": [0.0, 0.0, 0.0, 5.0],
           "lane_left": [[-10, 2], [30, 2], [70, 2]], "lane_right": [[-10, -2], [30, -2], [70, -2]],
           "stop_line": None, "v_max": 8.33}


def test_robot_defaults_and_padding():
    instance = parse_instance({"world": "robot", "state": [1, 2, 0.5], "goal": [5, 5]})
    assert instance.world == RobotWorld()
    np.testing.assert_array_equal(instance.parameters["previous_control"], [0, 0])
    assert instance.parameters["obstacles"].shape == (3, 3)
    assert np.all(instance.parameters["obstacles"][:, 2] == 0)  # far-away dummies
    assert not instance.has_reference


def test_more_obstacles_than_the_default_widen_the_structure():
    data = dict(ROBOT, obstacles=[[3, 0.5 * i, 0.4] for i in range(5)])
    instance = parse_instance(data)
    assert instance.world.n_obstacles == 5


def test_driving_polylines_are_padded_and_the_far_stop_line_is_ahead():
    instance = parse_instance(DRIVING)
    world = instance.world
    assert world == DrivingWorld()
    left = instance.parameters["lane_left"]
    assert left.shape == (world.n_segments + 1, 2)
    np.testing.assert_allclose(left[:, 1], 2.0)  # extended straight on
    assert np.all(np.diff(left[:, 0]) > 0)
    stop = instance.parameters["stop_line"]
    assert np.all(stop[:, 0] == pytest.approx(world.far_stop_line_distance))


def test_reference_selects_the_imitation_objective():
    reference = [[0.3 * k, 0, 0] for k in range(11)]
    instance = parse_instance(dict(ROBOT, reference={"states": reference}))
    assert instance.has_reference
    np.testing.assert_array_equal(instance.parameters["objective_weights"], [1, 0])


@pytest.mark.parametrize("data", [ROBOT, DRIVING, dict(ROBOT, reference={"states": [[0, 0, 0]] * 11}),
                                  dict(DRIVING, stop_line=[[20, -2], [20, 2]], obstacles=[[10, 0, 1]])])
def test_json_round_trip(data):
    instance = parse_instance(json.loads(json.dumps(data)))
    again = parse_instance(json.loads(json.dumps(instance_to_json(instance))))
    assert again.world == instance.world
    np.testing.assert_array_equal(again.parameter_vector, instance.parameter_vector)


BAD_INPUTS = [
    (dict(ROBOT, state=[0.0, float("nan"), 0.0]), "state[1]"),
    (dict(ROBOT, state=[0.0, float("inf"), 0.0]), "state[1]"),
    (dict(ROBOT, state=[0.0, 0.0]), "state"),
    (dict(ROBOT, obstacles=[[3.0, 0.5, -1.0]]), "obstacles[0][2]"),
    (dict(ROBOT, obstacles=[[3.0, 0.5]]), "obstacles[0]"),
    (dict(ROBOT, world="moon"), "world"),
    (dict(ROBOT, horizon=0), "horizon"),
    (dict(ROBOT, horizon=2.5), "horizon"),
    (dict(ROBOT, dt=0.0), "dt"),
    (dict(ROBOT, dt=-0.1), "dt"),
    (dict(ROBOT, goal=None), "goal"),
    (dict(ROBOT, goal="far"), "goal"),
    (dict(ROBOT, obstacle=[[1, 1, 1]]), "obstacle"),
    (dict(ROBOT, reference={"states": [[0, 0, 0]] * 3}), "reference.states"),
    (dict(ROBOT, previous_control=[True, 0.0]), "previous_control[0]"),
    (dict(DRIVING, lane_left=[[0, 2]]), "lane_left"),
    (dict(DRIVING, lane_right=[[0, -2], [10, -2], [10, -2]]), "lane_right[2]"),
    (dict(DRIVING, stop_line=[[20, 2], [20, 2]]), "stop_line"),
    (dict(DRIVING, v_max=-3), "v_max"),
    (dict(DRIVING, v_max=float("nan")), "v_max"),
    ({k: v for k, v in DRIVING.items() if k != "lane_left"}, "lane_left"),
    ({k: v for k, v in ROBOT.items() if k != "state"}, "state"),
    ([1, 2, 3], "<instance>"),
]


@pytest.mark.parametrize("data, field", BAD_INPUTS)
def test_bad_input_names_the_field(data, field):
    with pytest.raises(InstanceError) as error:
        parse_instance(data)
    assert error.value.field == field
    assert "\n" not in str(error.value)


def test_malformed_and_missing_files(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text('{"world": "robot", ')
    with pytest.raises(InstanceError) as error:
        load_instance(broken)
    assert error.value.field == "<json>" and "line 1" in str(error.value)
    with pytest.raises(InstanceError) as error:
        load_instance(tmp_path / "missing.json")
    assert error.value.field == "--instance"


def test_programmatic_instances_are_validated_too():
    world = RobotWorld()
    with pytest.raises(ValueError, match="initial_state"):
        world.instance([0, np.nan, 0], [1, 1])
    with pytest.raises(ValueError, match="horizon"):
        RobotWorld(horizon=0)
    with pytest.raises(ValueError, match="dt"):
        DrivingWorld(dt=-1.0)
    with pytest.raises(ValueError, match="n_obstacles"):
        RobotWorld(n_obstacles=-1)
