"""Hostile instances thrown at ``python -m solvers`` and the planners (hypothesis).

Every input must end in one of two ways: a one-line error naming a field (exit 2 from the CLI,
``InstanceError`` from the parser), or a plan whose status is one of the SolveStatus values
(exit 0). Never a traceback, never a hang: IPOPT and OSQP run with iteration and time limits,
and each example has a deadline.
"""

from __future__ import annotations

import json
import math
from datetime import timedelta

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcil_opt import InstanceError, Observation, ProblemInstance, SolveStatus, parse_instance
from solvers import make_planner
from solvers.cli import main

from ..learned_fixtures import trained

HOSTILE_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e-12, 1e12, -1e12, 1e308]),
    st.floats(-50, 50))
SANE = st.floats(-20, 20)
STATUSES = {status.value for status in SolveStatus}
FUZZ = settings(max_examples=25, deadline=timedelta(seconds=30), derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def numbers(n: int, hostile: bool) -> st.SearchStrategy:
    return st.lists(HOSTILE_NUMBERS if hostile else SANE, min_size=n, max_size=n)


def polyline(hostile: bool) -> st.SearchStrategy:
    point = st.tuples(HOSTILE_NUMBERS if hostile else SANE, HOSTILE_NUMBERS if hostile else SANE).map(list)
    return st.one_of(
        st.lists(point, min_size=0, max_size=6),  # empty, single points, zig-zags, self-intersections
        st.lists(st.just([1.0, 1.0]), min_size=2, max_size=4),  # zero-length segments only
        st.just([[0, -2], [50, -2], [0, 2], [50, 2]]),  # a self-intersecting corridor
    )


@st.composite
def robot_instances(draw) -> dict:
    hostile = draw(st.booleans())
    data = {"world": "robot", "state": draw(numbers(3, hostile)), "goal": draw(numbers(2, hostile)),
            "previous_control": draw(numbers(2, hostile)),
            "obstacles": draw(st.lists(numbers(3, hostile), max_size=5))}
    for name, choices in (("horizon", [10, 0, -3, 2.5, "ten", None]), ("dt", [0.3, 0.0, -0.3, math.nan])):
        if draw(st.booleans()):
            data[name] = draw(st.sampled_from(choices))
    if draw(st.booleans()):
        data["obstacles"] = draw(st.sampled_from([[[0.0, 0.0, 5.0]], [[1.0, 0.0, -1.0]], "many", [[1, 2]]]))
    return data


@st.composite
def driving_instances(draw) -> dict:
    hostile = draw(st.booleans())
    data = {"world": "driving", "state": draw(numbers(4, hostile)), "lane_left": draw(polyline(hostile)),
            "lane_right": draw(polyline(hostile))}
    if draw(st.booleans()):  # a well-formed corridor, so that solves are reached too
        data["lane_left"], data["lane_right"] = [[-10, 2], [70, 2]], [[-10, -2], [70, -2]]
    if draw(st.booleans()):
        data["stop_line"] = draw(st.one_of(st.none(), st.just([[5.0, -2.0], [5.0, 2.0]]), polyline(hostile)))
    if draw(st.booleans()):
        data["v_max"] = draw(HOSTILE_NUMBERS)
    return data


def _check_cli(method: str, data: dict, tmp_path, capsys) -> None:
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data, allow_nan=True))
    code = main([method, "--instance", str(path)])
    captured = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:")
        assert "Traceback" not in captured.err
    else:
        plan = json.loads(captured.out)
        assert plan["status"] in STATUSES
        assert all(v is None or math.isfinite(v) for v in plan["violations"].values())


@FUZZ
@given(data=robot_instances(), method=st.sampled_from(["ipopt", "ipopt-soft", "qp"]))
def test_cli_on_hostile_robot_instances(data, method, tmp_path, capsys):
    _check_cli(method, data, tmp_path, capsys)


@FUZZ
@given(data=driving_instances(), method=st.sampled_from(["ipopt", "ipopt-soft", "qp"]))
def test_cli_on_hostile_driving_instances(data, method, tmp_path, capsys):
    _check_cli(method, data, tmp_path, capsys)


@settings(max_examples=25, deadline=timedelta(seconds=30), derandomize=True)
@given(data=robot_instances(), image=st.sampled_from(["ok", "nan", "shape"]))
def test_learned_planners_on_hostile_robot_instances(data, image):
    policy, _ = trained("robot", "dcil")
    network = policy.config.network
    try:
        instance = parse_instance(data)
    except InstanceError as error:
        assert error.field
        return
    shape = (network.image_channels, network.image_size, network.image_size)
    pixels = {"ok": np.zeros(shape, np.float32), "nan": np.full(shape, np.nan, np.float32),
              "shape": np.zeros((1, 5, 5), np.float32)}[image]
    measurement = np.zeros(policy.measurement_size)  # the whole measurement; the network may see fewer
    observation = Observation(pixels, measurement, policy.observation_spec.px_per_m)  # drawn at the model's raster
    instance = ProblemInstance(instance.world, instance.parameters, observation)
    for method in ("dcil", "hybrid", "qp"):
        try:
            plan = make_planner(method, policy=policy).plan(instance)
        except ValueError as error:  # a wrong image shape or another structure (e.g. 4 obstacles): named
            assert ("image" in str(error) and image == "shape") or "structure its checkpoint" in str(error)
            continue
        assert plan.status.value in STATUSES
        if plan.status.is_success:
            assert np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))
        if image == "nan":
            assert plan.status is SolveStatus.NUMERICAL_ERROR
