"""Property-based tests of the constraint functions against their geometric meaning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from dcil_opt import NUMPY, DrivingWorld, Footprint, RobotWorld
from dcil_opt.geometry import signed_distance_to_line, signed_distance_to_polyline

coordinate = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


def rotation(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


@given(px=coordinate, py=coordinate, x0=coordinate, y0=coordinate, heading=angle,
       lengths=st.lists(st.floats(0.5, 10), min_size=1, max_size=6))
def test_polyline_distance_of_a_straight_polyline_is_the_line_distance(px, py, x0, y0, heading, lengths):
    """Collinear segments form a line: inside their span the distance is the exact line distance."""
    direction = np.array([math.cos(heading), math.sin(heading)])
    arc = np.concatenate([[0.0], np.cumsum(lengths)])
    polyline = np.array([x0, y0]) + arc[:, None] * direction
    along = (np.array([px, py]) - polyline[0]) @ direction
    assume(0.0 < along < arc[-1])
    expected = direction[0] * (py - y0) - direction[1] * (px - x0)  # cross product: left positive
    got = signed_distance_to_polyline(np.array([px]), np.array([py]), polyline, NUMPY)[0]
    assert abs(got - expected) < 1e-7 * max(1.0, abs(expected))


@given(points=st.lists(st.tuples(coordinate, coordinate), min_size=3, max_size=8),
       px=coordinate, py=coordinate, theta=angle, shift=st.tuples(coordinate, coordinate))
def test_polyline_distance_is_invariant_to_rigid_motion(points, px, py, theta, shift):
    polyline = np.array(points, float)
    assume(np.all(np.hypot(*np.diff(polyline, axis=0).T) > 1e-3))
    before = signed_distance_to_polyline(np.array([px]), np.array([py]), polyline, NUMPY)[0]
    r, t = rotation(theta), np.array(shift)
    moved = polyline @ r.T + t
    point = r @ np.array([px, py]) + t
    after = signed_distance_to_polyline(point[:1], point[1:], moved, NUMPY)[0]
    assert abs(abs(after) - abs(before)) < 1e-6 * max(1.0, abs(before))


@given(points=st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=8),
       px=coordinate, py=coordinate, split=st.floats(0.05, 0.95))
def test_splitting_a_segment_keeps_the_distance(points, px, py, split):
    """Resampling a boundary (a collinear extra vertex) leaves every distance unchanged."""
    polyline = np.array(points, float)
    assume(np.all(np.hypot(*np.diff(polyline, axis=0).T) > 1e-2))
    refined = np.insert(polyline, 1, polyline[0] + split * (polyline[1] - polyline[0]), axis=0)
    before = signed_distance_to_polyline(np.array([px]), np.array([py]), polyline, NUMPY)[0]
    after = signed_distance_to_polyline(np.array([px]), np.array([py]), refined, NUMPY)[0]
    assert abs(abs(before) - abs(after)) < 1e-6 * max(1.0, abs(before))


@given(px=coordinate, py=coordinate, a=st.tuples(coordinate, coordinate), b=st.tuples(coordinate, coordinate))
def test_line_distance_sign_flips_with_orientation(px, py, a, b):
    assume(math.dist(a, b) > 1e-3)
    line = np.array([a, b], float)
    forward = signed_distance_to_line(np.array([px]), np.array([py]), line, NUMPY)[0]
    backward = signed_distance_to_line(np.array([px]), np.array([py]), line[::-1], NUMPY)[0]
    assert abs(forward + backward) < 1e-9 * max(1.0, abs(forward))


@given(v=st.floats(-2, 2), omega=st.floats(-2, 2))
def test_control_bounds_hold_exactly_inside_the_box(v, omega):
    world = RobotWorld(horizon=1)
    nlp = world.nlp()
    instance = world.instance([0, 0, 0], [1, 0], previous_control=[v, omega])
    controls = np.array([[v, omega]])
    y = nlp.variables.join(nlp.unroll(instance.initial_state, controls), controls, NUMPY)
    values = nlp.group_values(y, instance.parameter_vector)["control_bounds"]
    inside = -0.5 <= v <= 1.0 and -0.7 <= omega <= 0.7
    assert bool(np.all(values <= 0)) == inside


@given(centre=st.tuples(coordinate, coordinate), radius=st.floats(0.1, 3.0), gap=st.floats(-3, 3), bearing=angle)
def test_obstacle_clearance_is_the_gap_to_the_required_distance(centre, radius, gap, bearing):
    world = RobotWorld(horizon=1, n_obstacles=1)
    nlp = world.nlp()
    distance = world.robot_radius + radius + world.obstacle_margin + gap
    assume(distance > 0)
    position = np.array(centre) + distance * np.array([math.cos(bearing), math.sin(bearing)])
    instance = world.instance([*position, 0.0], [0, 0], [[*centre, radius]])
    controls = np.zeros((1, 2))
    y = nlp.variables.join(nlp.unroll(instance.initial_state, controls), controls, NUMPY)
    values = nlp.group_values(y, instance.parameter_vector)["obstacles"]
    np.testing.assert_allclose(values, -gap, atol=1e-6)


@given(offset=st.floats(-3, 3), heading=st.floats(-0.3, 0.3))
def test_lane_corridor_matches_the_footprint_geometry(offset, heading):
    """On a straight lane the corridor values are the circles' lateral gaps to the boundaries."""
    world = DrivingWorld(horizon=1, n_segments=2)
    nlp = world.nlp()
    xs = np.array([-30.0, 0.0, 30.0])
    left = np.stack([xs, np.full(3, 2.0)], 1)
    right = np.stack([xs, np.full(3, -2.0)], 1)
    instance = world.instance([0.0, offset, heading, 0.0], left, right)
    controls = np.zeros((1, 2))
    y = nlp.variables.join(nlp.unroll(instance.initial_state, controls), controls, NUMPY)
    values = nlp.group_values(y, instance.parameter_vector)["lane_corridor"][:8].reshape(4, 2)
    footprint = Footprint.vehicle(world.vehicle.length, world.vehicle.width)
    circle_y = offset + np.array(footprint.offsets) * math.sin(heading)
    np.testing.assert_allclose(values[:, 0], footprint.radius - (2.0 - circle_y), atol=1e-6)
    np.testing.assert_allclose(values[:, 1], footprint.radius - (circle_y + 2.0), atol=1e-6)


def test_vehicle_footprint_numbers():
    footprint = Footprint.vehicle(4.909, 2.112)
    np.testing.assert_allclose(footprint.offsets, [-1.840875, -0.613625, 0.613625, 1.840875])
    assert abs(footprint.radius - math.hypot(4.909 / 8, 2.112 / 2)) < 1e-12


def test_sign_beyond_a_sharp_corner():
    """Closest to the tip of a 135-degree turn from outside: the point is on the right."""
    polyline = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    value = signed_distance_to_polyline(np.array([1.5]), np.array([0.2]), polyline, NUMPY)[0]
    assert value == pytest.approx(-np.hypot(0.5, 0.2))


@given(angles=st.lists(st.floats(0, 2 * math.pi), min_size=3, max_size=8, unique=True),
       radius=st.floats(1.0, 20.0), px=st.floats(-30, 30), py=st.floats(-30, 30))
def test_sign_is_inside_outside_of_a_counter_clockwise_convex_polygon(angles, radius, px, py):
    angles = np.sort(angles)
    assume(np.min(np.diff(np.r_[angles, angles[0] + 2 * math.pi])) > 0.1)
    vertices = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    # Counter-clockwise, so the interior is on the left; start and end at the middle of the
    # closing edge, so that every corner lies between two segments.
    middle = 0.5 * (vertices[-1] + vertices[0])
    polyline = np.vstack([middle, vertices, middle])
    value = signed_distance_to_polyline(np.array([px]), np.array([py]), polyline, NUMPY)[0]
    assume(abs(value) > 1e-6)
    from matplotlib.path import Path

    assert (value > 0) == Path(np.vstack([vertices, vertices[:1]])).contains_point((px, py))
