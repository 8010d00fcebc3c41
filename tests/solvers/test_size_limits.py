"""Every size limit of an instance (dcil_opt.limits) is refused by ``python -m solvers`` with one line
naming the field and exit 2, in at most 1 s; ``--time-limit`` bounds the whole call, building the
structure included."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from dcil_opt import SolveStatus, parse_instance
from dcil_opt.limits import DRIVING_LIMITS, MAX_IMAGE_SIDE_PX, MAX_INSTANCE_BYTES, PARKING_LIMITS, ROBOT_LIMITS
from solvers import deadline
from solvers.cli import main
from solvers.ipopt import IpoptOptions, IpoptPlanner
from solvers.qp import QpSafetyLayer
from studies.tools import size_limits as sizes

REFUSAL_BOUND_S = 1.0  # the bound; a refusal measured here takes milliseconds
H, N, P = ROBOT_LIMITS.horizon, ROBOT_LIMITS.obstacles, DRIVING_LIMITS.boundary_points


def image_of(side: int, channels: int = 1) -> dict:
    return {**sizes.robot_instance(), "image": np.zeros((channels, side, side)).tolist(), "image_px_per_m": 10.0,
            "measurement": [0.0, 0.0, 8.0, 0.0]}


BREACHES = {  # limit -> (instance, the field the error names)
    "robot horizon": (sizes.robot_instance(horizon=H + 1), "horizon"),
    "robot obstacles": (sizes.robot_instance(obstacles=N + 1), "obstacles"),
    "robot obstacle rows": (sizes.robot_instance(horizon=100, obstacles=ROBOT_LIMITS.obstacle_rows // 100 + 1),
                            "obstacles"),
    "driving horizon": (sizes.driving_instance(horizon=DRIVING_LIMITS.horizon + 1), "horizon"),
    "driving boundary points": (sizes.driving_instance(segments=P), "lane_left"),
    "driving corridor terms": (sizes.driving_instance(horizon=40, segments=DRIVING_LIMITS.corridor_terms // 40 + 1),
                               "lane_left"),
    "driving obstacles": (sizes.driving_instance(obstacles=DRIVING_LIMITS.obstacles + 1), "obstacles"),
    "driving obstacle rows": (sizes.driving_instance(horizon=40, obstacles=DRIVING_LIMITS.obstacle_rows // 40 + 1),
                              "obstacles"),
    "parking horizon": (sizes.parking_instance(horizon=PARKING_LIMITS.horizon + 1), "horizon"),
    "parking boxes": (sizes.parking_instance(boxes=PARKING_LIMITS.obstacles + 1), "boxes"),
    "parking obstacle rows": (sizes.parking_instance(horizon=40, boxes=PARKING_LIMITS.obstacle_rows // 40 + 1),
                              "boxes"),
    "image side": (image_of(MAX_IMAGE_SIDE_PX + 1), "image"),
    "image channels": (image_of(8, channels=4), "image"),
}


def run_timed(argv: list[str]) -> tuple[int, float]:
    started = time.perf_counter()
    code = main(argv)
    return code, time.perf_counter() - started


@pytest.mark.parametrize("limit", sorted(BREACHES))
def test_a_size_limit_breach_is_one_line_exit_2_within_a_second(limit, tmp_path, capsys):
    data, field = BREACHES[limit]
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data))
    code, elapsed = run_timed(["ipopt", "--instance", str(path)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith(f"error: {field}"), lines
    assert "at most" in lines[0] or "<=" in lines[0]
    assert elapsed <= REFUSAL_BOUND_S


def test_each_limit_alone_is_accepted(tmp_path):
    """At each limit (the others at their defaults) the instance parses: the limits are inclusive."""
    at_limits = (sizes.robot_instance(horizon=H), sizes.robot_instance(obstacles=N),
                 sizes.driving_instance(horizon=DRIVING_LIMITS.horizon, segments=10),
                 sizes.driving_instance(horizon=10, segments=P - 1), image_of(MAX_IMAGE_SIDE_PX),
                 sizes.parking_instance(horizon=PARKING_LIMITS.horizon), sizes.parking_instance(boxes=10),
                 sizes.parking_instance(horizon=40, boxes=PARKING_LIMITS.obstacle_rows // 40))
    for data in at_limits:
        assert parse_instance(data).world is not None


def test_an_instance_file_over_the_size_limit_is_refused_unread(tmp_path, capsys):
    path = tmp_path / "big.json"
    with path.open("w") as stream:  # a valid instance padded with whitespace past the limit
        stream.write(json.dumps(sizes.robot_instance()) + " " * MAX_INSTANCE_BYTES)
    code, elapsed = run_timed(["ipopt", "--instance", str(path)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: --instance:") and "MiB" in lines[0]
    assert elapsed <= REFUSAL_BOUND_S


def test_the_time_limit_covers_building_the_structure(tmp_path, capsys):
    """A driving structure of this size takes seconds to build, more than the limit: the answer is a
    time_limit plan (the previous control held), not a wait for the build."""
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(sizes.driving_instance(horizon=33, segments=11)))  # a structure no other test builds
    assert main(["ipopt", "--instance", str(path), "--time-limit", "0.5", "--out", str(tmp_path / "plan.json")]) == 0
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["status"] == "time_limit" and plan["diagnostics"]["held_previous_control"] is True
    assert len(plan["states"]) == 34 and plan["iterations"] == 0
    assert main(["ipopt", "--instance", str(path), "--time-limit", "0"]) == 2
    assert "--time-limit" in capsys.readouterr().err


def _in_a_thread(work):
    """``work()`` in another thread (no SIGALRM there: only the solvers' own deadline checks act)."""
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("value", work()))
    thread.start()
    thread.join()
    return result["value"]


def test_ipopt_and_the_qp_stop_at_the_deadline(robot_instance):
    ipopt = IpoptPlanner(IpoptOptions(stop_at_deadline=True))
    assert ipopt.plan(robot_instance).status is SolveStatus.SOLVED  # no deadline: solved as usual

    def past_deadline(planner):
        with deadline.wall_clock_limit(0.0):
            return planner.plan(robot_instance)

    stopped = _in_a_thread(lambda: past_deadline(ipopt))
    assert stopped.status is SolveStatus.TIME_LIMIT
    assert stopped.diagnostics["return_status"] == "User_Requested_Stop"
    qp = _in_a_thread(lambda: past_deadline(QpSafetyLayer()))
    assert qp.status is SolveStatus.TIME_LIMIT
