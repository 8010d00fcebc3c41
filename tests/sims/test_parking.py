"""The parking world's own geometry on known answers (its registry-wide coverage is elsewhere):
the box signed distance, the terminal set in IPOPT's plan, and a start inside a box's margin."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import NUMPY
from dcil_opt.worlds.parking import BOX_DISTANCE_SMOOTHING_M, ParkingWorld, box_signed_distance
from solvers import make_planner
from studies.framework.episodes import environment
from studies.worlds import study_world


@pytest.mark.parametrize("point, distance", [((3.0, 0.0), 2.0), ((4.0, 6.0), 5.0), ((0.5, 0.0), -0.5),
                                              ((0.0, -1.5), -0.5), ((1.0, 0.0), 0.0)])
def test_box_signed_distance_on_known_points(point, distance):
    box = np.array([0.0, 0.0, 1.0, 2.0])  # centre (0, 0), half-sizes 1 m along x and 2 m along y
    assert box_signed_distance(np.array(point[0]), np.array(point[1]), box, NUMPY) == pytest.approx(
        distance, abs=BOX_DISTANCE_SMOOTHING_M)


def test_ipopt_plans_end_at_rest_clear_of_the_boxes():
    world = ParkingWorld()
    boxes = [[0.0, 2.5, 2.2, 0.9], [0.0, -2.5, 2.2, 0.9], [4.1, 0.0, 0.3, 6.4]]
    plan = make_planner("ipopt").plan(world.instance([-10.0, 1.0, 0.1, 1.0], [0.0, 0.0, 0.0], boxes))
    assert plan.status.is_success
    assert abs(plan.states[-1, 3]) <= world.terminal_speed + 1e-6
    assert plan.violations["boxes"] <= 1e-6 and plan.states[-1, 0] > -10.0  # it drove towards the bay


def test_a_margin_start_is_that_deep_inside_the_added_box_margin():
    for depth in (0.03, 0.06, 0.09):
        env = environment(study_world("parking").scenario(2, margin_depth_m=depth))
        assert env.constraint_violation(env.initial_state()) == pytest.approx(depth, abs=1e-6)
        assert env.clearance(env.initial_state()) > 0.0  # inside the margin, not touching
    with pytest.raises(ValueError, match="margin_depth_m"):
        environment(study_world("parking").scenario(2, margin_depth_m=0.2))
