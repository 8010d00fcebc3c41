"""Robot and driving worlds: generators, per-step parameters, rasters, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import NUMPY
from sims import (
    DrivingEnvironment,
    DrivingEpisode,
    RobotEnvironment,
    RobotEpisode,
    RobotEpisodeConfig,
    generate_robot_episode,
    generate_town,
    make_route,
)
from sims.geometry import to_local
from sims.raster import BEV_COLOURS, RasterSpec, bev_raster, occupancy_raster
from sims.robot import closest_front_obstacles, robot_measurement


def test_robot_episodes_are_seeded_and_keep_start_and_goal_clear():
    for seed in range(20):
        episode = generate_robot_episode(seed)
        again = generate_robot_episode(seed)
        np.testing.assert_array_equal(episode.obstacles, again.obstacles)
        radii = episode.obstacles[:, 2]
        assert np.all((radii >= 0.1) & (radii <= 3.0))
        start_gap = np.hypot(*(episode.obstacles[:, :2] - episode.start[:2]).T) - radii
        goal_gap = np.hypot(*(episode.obstacles[:, :2] - episode.goal).T) - radii
        assert np.all(start_gap > 1.1) and np.all(goal_gap > 1.1 + episode.goal_radius)
        centres = episode.obstacles[:, :2]
        distance = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))
        np.fill_diagonal(distance, np.inf)
        assert np.all(distance >= radii[:, None] + radii[None] - 1e-9)  # no overlap
    assert not np.array_equal(generate_robot_episode(1).obstacles, generate_robot_episode(2).obstacles)


def test_closest_obstacles_are_in_the_front_half_plane():
    obstacles = np.array([[-2.0, 0.0, 0.5], [3.0, 0.0, 0.5], [6.0, 1.0, 0.5], [1.0, 4.0, 0.5], [10.0, 0, 0.5]])
    chosen = closest_front_obstacles(obstacles, np.array([0.0, 0.0, 0.0]), 3)
    np.testing.assert_array_equal(chosen[:, 0], [3.0, 1.0, 6.0])  # the one behind is left out
    turned = closest_front_obstacles(obstacles, np.array([0.0, 0.0, np.pi]), 3)
    assert turned[0, 0] == -2.0 and len(turned) == 1


def test_robot_instance_and_measurement():
    episode = generate_robot_episode(4)
    env = RobotEnvironment(episode)
    state = env.initial_state()
    instance = env.instance(state, np.array([0.5, 0.1]), 0.0, observe=env.default_observation())
    assert instance.observation.image.shape == (1, 128, 128)
    m = instance.observation.measurement
    local = to_local(episode.goal, state)
    np.testing.assert_allclose(m, [0.5, 0.1, np.hypot(*local), np.arctan2(local[1], local[0])])
    assert instance.parameters["obstacles"].shape == (3, 3)
    np.testing.assert_allclose(robot_measurement(np.array([0, 0, np.pi / 2]), np.zeros(2), np.array([0, 5.0])),
                               [0, 0, 5.0, 0.0], atol=1e-12)


def test_occupancy_raster_puts_an_obstacle_on_the_expected_pixels():
    spec = RasterSpec(size_px=128, px_per_m=10.0)
    image = occupancy_raster(np.array([[13.0, 5.0, 0.5]]), np.array([10.0, 5.0, 0.0]), spec)[0]
    rows, cols = np.nonzero(image)
    # 3 m straight ahead: 30 px above the centre row 64, on the centre column.
    assert abs(rows.mean() + 0.5 - 34.0) < 0.5 and abs(cols.mean() + 0.5 - 64.0) < 0.5
    assert abs(len(rows) - np.pi * 5.0**2) < 6  # a 5 px radius disc
    left = occupancy_raster(np.array([[0.0, 2.0, 0.3]]), np.array([0.0, 0.0, 0.0]), spec)[0]
    assert np.nonzero(left)[1].mean() < 64 - 15  # the robot's left is the image's left
    rotated = occupancy_raster(np.array([[0.0, 3.0, 0.5]]), np.array([0.0, 0.0, np.pi / 2]), spec)[0]
    np.testing.assert_array_equal(rotated, image)  # robot-centric: same picture when turned to face it


def test_robot_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="n_obstacles"):
        RobotEpisodeConfig(n_obstacles=(-1, 3))
    with pytest.raises(ValueError, match="start"):
        RobotEpisode(0, np.array([0.0, np.nan, 0.0]), np.zeros(2), 1.0, np.zeros((0, 3)), 10.0)
    with pytest.raises(ValueError, match="obstacle_radius"):
        RobotEpisodeConfig(obstacle_radius=(-1.0, 2.0))


def test_town_families_differ_and_have_no_dead_ends():
    train, test = generate_town("train", 0), generate_town("test", 0)
    assert train.nodes.shape != test.nodes.shape
    for town in (train, test):
        degrees = [len(town.neighbours(i)) for i in range(len(town.nodes))]
        assert min(degrees) >= 2 and town.lit
    def bulge(road: np.ndarray) -> float:
        """Largest distance (m) of the road centreline from the straight chord."""
        chord = (road[-1] - road[0]) / np.hypot(*(road[-1] - road[0]))
        rel = road - road[0]
        return float(np.max(np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0])))

    assert max(bulge(r) for r in test.roads.values()) > 1.0  # the test family has curves ...
    assert max(bulge(r) for r in train.roads.values()) < 1e-9  # ... the train family does not
    with pytest.raises(ValueError, match="unknown town family"):
        generate_town("Town07", 0)


def test_routes_stay_on_the_road_and_stop_lines_face_the_driver():
    for seed in range(5):
        env = DrivingEnvironment(DrivingEpisode("test", 0, seed))
        route = env.route
        assert route.length_m >= 300.0
        for point_index in range(1, len(route.centreline), 3):
            delta = route.centreline[point_index] - route.centreline[point_index - 1]
            state = np.array([*route.centreline[point_index], np.arctan2(delta[1], delta[0]), 5.0])
            assert not env.off_road(state)
        for s_line, line in route.stop_lines:
            before = route.start_state(at_m=s_line - 5.0)
            a, b = line.points
            cross = (b - a)[0] * (before[1] - a[1]) - (b - a)[1] * (before[0] - a[0])
            assert cross > 0  # the approaching car is on the permitted (left) side


def test_driving_instance_corridor_contains_a_centred_car():
    env = DrivingEnvironment(DrivingEpisode("train", 0, 3))
    state = env.initial_state()
    instance = env.instance(state, np.zeros(2), 0.0)
    nlp = instance.world.nlp()
    controls = np.zeros((nlp.horizon, 2))
    y = nlp.variables.join(nlp.unroll(state, controls, NUMPY), controls, NUMPY)
    corridor = nlp.group_values(y, instance.parameter_vector)["lane_corridor"]
    assert corridor[:8].max() < -0.5  # k = 1: every circle well inside its lane
    assert instance.observation.measurement.shape == (5,)


def test_wrong_lane_spawn_is_outside_the_corridor():
    env = DrivingEnvironment(DrivingEpisode("train", 0, 3, lateral_offset_m=4.0))
    state = env.initial_state()
    _, lateral = env.locate(state)
    assert abs(lateral - 4.0) < 1e-6
    events, _ = env.judge(state, state, 0.1)
    assert "wrong_lane" in events and "outside_lane" in events


def test_bev_raster_colours_the_route_lane_and_the_ego():
    env = DrivingEnvironment(DrivingEpisode("train", 0, 3))
    state = env.initial_state()
    image = bev_raster(env.frame(state, 0.0)).transpose(1, 2, 0)
    spec = env.config.raster
    assert image.shape == (192, 192, 3) and image.dtype == np.uint8
    assert tuple(image[int(spec.ego_pixel[0]), int(spec.ego_pixel[1])]) == BEV_COLOURS["ego"]
    # Route centre 8 m ahead of the car is route-coloured; 6 m to its left is the opposite lane (road).
    ahead = env.route.start_state(at_m=13.0)
    row, col = spec.world_to_pixel(ahead[None, :2], state)[0]
    assert tuple(image[int(row), int(col)]) == BEV_COLOURS["route"]
    left = ahead[:2] + 4.0 * np.array([-np.sin(ahead[2]), np.cos(ahead[2])])
    row, col = spec.world_to_pixel(left[None], state)[0]
    assert tuple(image[int(row), int(col)]) == BEV_COLOURS["road"]
    # The lane marking lies between the two (2 m left of the route centre).
    marking = ahead[:2] + 2.0 * np.array([-np.sin(ahead[2]), np.cos(ahead[2])])
    row, col = spec.world_to_pixel(marking[None], state)[0]
    patch = image[int(row) - 1:int(row) + 2, int(col) - 1:int(col) + 2].reshape(-1, 3)
    assert any(tuple(p) == BEV_COLOURS["lane_marking"] for p in patch)


def test_driving_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown town family"):
        DrivingEnvironment(DrivingEpisode("Town99", 0, 0))
    with pytest.raises(ValueError, match="finite"):
        DrivingEpisode("train", 0, 0, lateral_offset_m=float("nan"))
    with pytest.raises(ValueError, match="no road"):
        from sims.town import route_through

        route_through(generate_town("train", 0), [0, 5])
    assert make_route(generate_town("train", 0), 1).length_m > 300


def test_a_red_line_stays_imposed_until_the_car_can_no_longer_stop_before_crossing_it():
    """Red: imposed while full braking stops the front circle's centre (where a crossing is
    judged) before the line, even with the circle's edge over it; yellow: the expert's rule, the
    footprint's edge at the yellow deceleration."""
    env = DrivingEnvironment(DrivingEpisode("test", 0, 0, 200.0))
    front, radius = max(env.world.footprint.offsets), env.world.footprint.radius
    s_line, points = 100.0, np.array([[0.0, -2.0], [0.0, 2.0]])

    def imposed(colour: str, gap_m: float, speed: float) -> bool:  # gap: the front centre to the line
        env._s = s_line - front - gap_m
        env.next_light = lambda time_s: (s_line, points, colour)
        return env.active_stop_line(np.array([0.0, 0.0, 0.0, speed]), 0.0) is not None

    full, yellow = -env.world.acceleration_bounds[0], env.config.yellow_deceleration
    assert imposed("red", radius / 2, 0.0) and imposed("red", radius / 2, 0.9 * np.sqrt(full * radius))
    assert not imposed("red", radius / 2, 1.1 * np.sqrt(full * radius))  # too fast to stop: running it
    assert imposed("yellow", radius + 2.0, 0.9 * np.sqrt(2 * yellow * 2.0))
    assert not imposed("yellow", radius + 2.0, 1.1 * np.sqrt(2 * yellow * 2.0))
    assert not imposed("yellow", radius / 2, 0.0) and not imposed("green", 10.0, 0.0)
