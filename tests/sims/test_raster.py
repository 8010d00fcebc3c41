"""The fast bird's-eye view against the slow reference painter, the painters, and corridor scenes."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from sims import DrivingEnvironment, DrivingEpisode
from sims.raster import BEV_COLOURS, RasterSpec, bev, bev_raster, corridor_scene, render_bev
from sims.raster._reference import reference_bev_raster
from sims.raster.paint import fill_disc, fill_polygons
from sims.town import offset_polyline

# The profiles' driving field of view (38.4 m, the ego 40/192 of the height above the bottom).
SPECS = {size: RasterSpec(size_px=size, px_per_m=size / 38.4, ego_row=size * (1 - 40 / 192)) for size in (96, 192)}


def _frames():
    """(environment, arclength, state, time) on three routes: the car at several arclengths, some
    off the lane centre and turned, one frame near a stop line (so a light shows)."""
    for family, town_seed, route_seed in (("train", 0, 3), ("test", 0, 0), ("train", 1, 5)):
        env = DrivingEnvironment(DrivingEpisode(family, town_seed, route_seed))
        route = env.route
        stops = [s for s, _ in route.stop_lines if 20.0 < s < route.length_m - 5.0]
        for k, at_m in enumerate([10.0, 0.45 * route.length_m, *(stops[:1] and [stops[0] - 8.0])]):
            state = route.start_state(speed=5.0, lateral_offset=0.6 * (k - 1), heading_offset=0.15 * (k - 1),
                                      at_m=at_m)
            yield env, at_m, state, 3.0 * k


FRAMES = list(_frames())


def _bev(frame, spec, painter=bev_raster):
    env, at_m, state, time_s = frame
    env.place_at(at_m)  # the frames share their environment
    return painter(env.frame(state, time_s), spec)


@pytest.mark.parametrize("size", sorted(SPECS))
def test_the_fast_bev_agrees_with_the_reference_painter(size):
    spec = SPECS[size]
    lights = 0
    for frame in FRAMES:
        fast, slow = _bev(frame, spec), _bev(frame, spec, reference_bev_raster)
        assert fast.shape == (3, size, size) and fast.dtype == np.uint8
        agreement = np.mean(np.all(fast == slow, axis=0))
        assert agreement >= 0.97, f"{frame[0].episode_id} at {frame[1]} m: {agreement:.3f}"
        colours = {tuple(p) for p in fast.reshape(3, -1).T}
        assert {BEV_COLOURS["ego"], BEV_COLOURS["route"], BEV_COLOURS["road"]} <= colours
        lights += any(BEV_COLOURS[f"light_{c}"] in colours for c in ("green", "yellow", "red"))
        row, col = spec.ego_pixel
        assert tuple(fast[:, int(row), int(col)]) == BEV_COLOURS["ego"]
    assert lights >= 1  # a stop line was drawn


def test_the_bev_is_deterministic_and_does_not_depend_on_the_cache():
    spec = SPECS[96]
    first = _bev(FRAMES[1], spec)
    _bev(FRAMES[-1], spec)  # another town in between
    np.testing.assert_array_equal(_bev(FRAMES[1], spec), first)
    bev._WORLD_RASTERS.clear()  # drawn anew
    np.testing.assert_array_equal(_bev(FRAMES[1], spec), first)


def test_polygon_fill_matches_a_point_in_path_test():
    rng = np.random.default_rng(0)
    centres = np.stack(np.meshgrid(np.arange(40) + 0.5, np.arange(50) + 0.5, indexing="ij"), -1).reshape(-1, 2)
    for _ in range(20):
        n = int(rng.integers(3, 9))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = rng.uniform(3, 25, n)
        vertices = np.array([20.3, 24.7]) + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
        labels = np.zeros((40, 50), np.uint8)
        fill_polygons(labels, [vertices], [3])
        expected = Path(np.vstack([vertices, vertices[:1]]), closed=True).contains_points(centres).reshape(40, 50)
        assert np.mean((labels == 3) == expected) > 0.995  # only centres on an edge may differ
        assert set(np.unique(labels)) <= {0, 3}


def test_painting_never_lowers_a_label_and_discs_are_round():
    labels = np.full((20, 20), 5, np.uint8)
    fill_polygons(labels, [np.array([[0.0, 0.0], [0.0, 20.0], [20.0, 20.0], [20.0, 0.0]])], [2])
    assert np.all(labels == 5)
    labels = np.zeros((21, 21), np.uint8)
    fill_disc(labels, np.array([10.5, 10.5]), 5.0, 1)
    rows, cols = np.nonzero(labels)
    assert np.all(np.hypot(rows + 0.5 - 10.5, cols + 0.5 - 10.5) <= 5.0)
    assert labels.sum() == 81  # the centres within 5 px of a pixel centre: 81 of them


def test_a_corridor_scene_draws_the_lane_the_opposite_lane_and_a_red_stop_line():
    spec = SPECS[96]
    x = np.linspace(-5.0, 40.0, 11)
    centre = np.stack([x, np.zeros_like(x)], 1)
    # 2.1 m: the left boundary then passes 0.1 m from a row of pixel centres (a marking 0.3 m wide
    # on a pixel boundary would touch no centre at 2.5 px/m).
    left, right = offset_polyline(centre, 2.1), offset_polyline(centre, -2.1)
    stop_line = np.array([[25.0, -2.0], [25.0, 2.0]])
    scene = corridor_scene(left, right, np.array([0.0, 0.0, 0.0]), (4.9, 2.1), stop_line, opposite_lane_m=4.0)
    image = render_bev(scene, spec)

    def colour(point):
        row, col = spec.world_to_pixel(np.array(point), np.zeros(3))[0].astype(int)
        return tuple(image[:, row, col])

    assert colour([0.0, 0.0]) == BEV_COLOURS["ego"]
    assert colour([10.0, 1.0]) == BEV_COLOURS["route"]
    assert colour([10.0, 4.0]) == BEV_COLOURS["road"]  # the opposite lane
    assert colour([10.0, 8.0]) == (0, 0, 0)
    assert colour([25.0, 0.0]) == BEV_COLOURS["light_red"]
    row, col = spec.world_to_pixel(np.array([[12.0, 2.1]]), np.zeros(3))[0].astype(int)  # the left boundary
    patch = image[:, row - 1:row + 2, col - 1:col + 2].reshape(3, -1).T
    assert BEV_COLOURS["lane_marking"] in {tuple(p) for p in patch}
    # Without the opposite lane only the corridor is road, and no marking is drawn.
    plain = render_bev(corridor_scene(left, right, np.array([0.0, 0.0, 0.0]), (4.9, 2.1)), spec)
    colours = {tuple(p) for p in plain.reshape(3, -1).T}
    assert BEV_COLOURS["lane_marking"] not in colours and BEV_COLOURS["light_red"] not in colours
    with pytest.raises(ValueError, match="polylines"):
        corridor_scene(left[:1], right, np.zeros(3), (4.9, 2.1))
    with pytest.raises(ValueError, match="light"):
        corridor_scene(left, right, np.zeros(3), (4.9, 2.1), stop_line, light="blue")
