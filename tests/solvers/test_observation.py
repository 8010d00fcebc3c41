"""Every method plans from the same plain instance file: learned planners render their observation
from the instance, and an explicit observation that does not match the model is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dcil_opt import DrivingWorld, RobotWorld, parse_instance
from dcil_opt.observation import ObservationError
from dcil_opt.training import load_checkpoint, save_checkpoint
from solvers import LearnedPlanner
from solvers.cli import main

from ..learned_fixtures import trained

ROBOT = {"world": "robot", "state": [0.0, 0.0, 0.0], "previous_control": [0.0, 0.0],
         "obstacles": [[3.0, 0.5, 1.0]], "goal": [8.0, 0.0]}
DRIVING = {"world": "driving", "state": [0.0, 0.0, 0.0, 5.0], "previous_control": [0.0, 0.0],
           "lane_left": [[-10, 2], [70, 2]], "lane_right": [[-10, -2], [70, -2]],
           "stop_line": [[30, -2], [30, 2]], "v_max": 8.33}
INSTANCES = {"robot": ROBOT, "driving": DRIVING}


def checkpoint(tmp_path: Path, world: str, method: str) -> Path:
    policy, log = trained(world, method)
    path = tmp_path / f"{world}-{method}.pt"
    save_checkpoint(path, policy, RobotWorld() if world == "robot" else DrivingWorld(), log)
    return path


def cli_plan(tmp_path: Path, capsys, method: str, data: dict, model: Path | None) -> dict:
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data))
    argv = [method, "--instance", str(path)] + ([] if model is None else ["--model", str(model)])
    assert main(argv) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("world", ["robot", "driving"])
def test_dcil_hybrid_and_il_plan_from_a_plain_instance_file(world, tmp_path, capsys):
    data = INSTANCES[world]
    dcil = cli_plan(tmp_path, capsys, "dcil", data, checkpoint(tmp_path, world, "dcil"))
    assert dcil["status"] == "solved" and dcil["violations"]["dynamics"] <= 1e-5
    hybrid = cli_plan(tmp_path, capsys, "hybrid", data, checkpoint(tmp_path, world, "dcil"))
    assert hybrid["status"] in ("solved", "solved_inaccurate", "fallback", "infeasible", "max_iter")
    if hybrid["status"] == "solved":
        assert max(hybrid["violations"].values()) <= 1e-6  # every group and the dynamics
    il = cli_plan(tmp_path, capsys, "il", data, checkpoint(tmp_path, world, "il"))
    assert il["status"] == "solved" and len(il["states"]) == len(dcil["states"])
    direct = cli_plan(tmp_path, capsys, "ipopt", data, None)  # the same file, a direct method
    assert direct["status"] == "solved"


def test_the_rendered_observation_is_what_the_simulator_draws_of_the_same_obstacles():
    policy, _ = trained("robot", "dcil")
    planner = LearnedPlanner(policy)
    instance = parse_instance(ROBOT)
    rendered = planner.observe(instance)
    spec = policy.observation_spec
    assert rendered.image.shape == spec.image_shape and rendered.px_per_m == spec.px_per_m
    assert rendered.image.max() == 1.0  # the obstacle 3 m ahead is in view
    np.testing.assert_allclose(rendered.measurement, [0.0, 0.0, 8.0, 0.0])


@pytest.mark.parametrize("change, field", [("px_per_m", "image_px_per_m"), ("size", "image")])
def test_an_image_of_another_raster_is_refused_with_one_line(change, field, tmp_path, capsys):
    model = checkpoint(tmp_path, "robot", "dcil")
    spec = load_checkpoint(model)[0].observation_spec
    size = spec.size_px if change == "px_per_m" else spec.size_px // 2
    px_per_m = spec.px_per_m * 2 if change == "px_per_m" else spec.px_per_m
    data = {**ROBOT, "image": np.zeros((1, size, size)).tolist(), "image_px_per_m": px_per_m,
            "measurement": [0.0, 0.0, 8.0, 0.0]}
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data))
    assert main(["dcil", "--model", str(model), "--instance", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {field}:"), err


def test_an_explicit_observation_is_checked_against_the_spec():
    policy, _ = trained("robot", "dcil")
    spec = policy.observation_spec
    planner = LearnedPlanner(policy)
    image = np.full(spec.image_shape, 255.0)  # a uint8-style image for a [0, 1] occupancy model
    instance = parse_instance({**ROBOT, "image": image.tolist(), "image_px_per_m": spec.px_per_m,
                               "measurement": [0.0, 0.0, 8.0, 0.0]})
    with pytest.raises(ObservationError, match="^image: values span"):
        planner.plan(instance)
    no_resolution = parse_instance({**ROBOT, "image": np.zeros(spec.image_shape).tolist(),
                                    "measurement": [0.0, 0.0, 8.0, 0.0]})
    with pytest.raises(ObservationError, match="^image_px_per_m: is required"):
        planner.plan(no_resolution)
