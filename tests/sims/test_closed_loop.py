"""The simulator with experts and with IPOPT; failure policies; the true kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import NUMPY, Plan, SolveStatus, Unicycle
from sims import (
    DrivingEnvironment,
    DrivingEpisode,
    FailurePolicy,
    Outcome,
    PlannerController,
    RobotEnvironment,
    SimulatorConfig,
    UnicycleFlatnessTracker,
    VehiclePidTracker,
    generate_robot_episode,
    run_episode,
)
from sims.driver import NOISY_DRIVER, RuleBasedDriver
from sims.dwa import DwaExpert
from sims.metrics import driving_episode_metrics
from sims.simulator import rk4_step
from sims.trackers import tracker_settings
from solvers import make_planner


def test_rk4_matches_the_closed_form_unicycle_arc():
    v, omega, t = 1.0, 0.5, 2.0
    end = rk4_step(Unicycle(), np.zeros(3), np.array([v, omega]), t, 0.05)
    expected = [v / omega * np.sin(omega * t), v / omega * (1 - np.cos(omega * t)), omega * t]
    np.testing.assert_allclose(end, expected, atol=1e-7)


def test_flatness_tracker_recovers_planned_controls():
    world = generate_robot_episode(0).world
    nlp = world.nlp()
    controls = np.column_stack([np.linspace(0.2, 0.8, 10), np.linspace(-0.3, 0.4, 10)])
    states = nlp.unroll(np.array([1.0, 2.0, 0.3]), controls, NUMPY)
    tracker = UnicycleFlatnessTracker()
    for k in range(9):
        got = tracker.control(states, world.dt, k * world.dt, states[k], 0.1)
        np.testing.assert_allclose(got, controls[k], atol=1e-9)


def test_vehicle_tracker_feeds_the_planned_braking_forward():
    """On a plan that brakes at 3 m/s^2 and a state on it, the feed-forward tracker commands the
    plan's -3 m/s^2 (its speed loop has nothing to correct); without it the loop commands about
    0.6 of it, the lag the option removes."""
    dt, n = 0.2, 21
    speeds = 10.0 - 3.0 * dt * np.arange(n)
    positions = np.cumsum(np.concatenate([[0.0], speeds[:-1] * dt - 1.5 * dt * dt]))
    plan = np.column_stack([positions, np.zeros(n), np.zeros(n), speeds])
    state = plan[3]
    fed = VehiclePidTracker(acceleration_feedforward=True, speed_lookahead_s=0.0)
    assert fed.control(plan, dt, 3 * dt, state, 0.1)[0] == pytest.approx(-3.0, abs=1e-6)
    # The default loop: speed error -0.9 m/s at 0.3 s ahead, kp 2, ki 0.1 on one 0.1 s step of it.
    assert VehiclePidTracker().control(plan, dt, 3 * dt, state, 0.1)[0] == pytest.approx(2.0 * -0.9 + 0.1 * -0.09, abs=1e-6)


def test_vehicle_tracker_steers_straight_on_a_stopping_plan_whose_last_step_backs_up():
    """A car braking to a stop along the x axis, its plan 1.6 m long (shorter than the 3 m
    look-ahead) and its last step 2 cm backwards (a learned plan's slightly negative final speed):
    the look-ahead point lies ahead along the plan's final heading, so the wheel stays straight.
    Extended along that last step instead, the point was behind the car: full lock (the DCIL lane
    departures at red lights)."""
    x = np.array([0.0, 0.5, 0.9, 1.2, 1.4, 1.55, 1.6, 1.62, 1.6])
    speeds = np.concatenate([np.linspace(3.0, 0.0, len(x) - 1), [-0.1]])
    plan = np.column_stack([x, np.zeros_like(x), np.zeros_like(x), speeds])
    tracker = VehiclePidTracker(acceleration_feedforward=True, speed_lookahead_s=0.0)
    assert tracker.control(plan, 0.2, 0.0, plan[0], 0.1)[1] == pytest.approx(0.0, abs=1e-9)
    point = tracker._lookahead_point(plan, plan[0])
    assert point[0] > 1.6 and point[1] == pytest.approx(0.0)
    assert tracker_settings(tracker)["revision"] == 1  # the behaviour change keys on-policy data anew


def test_dwa_expert_reaches_95_percent_of_100_goals():
    outcomes = [run_episode(RobotEnvironment(generate_robot_episode(seed)), DwaExpert()).outcome for seed in range(100)]
    assert outcomes.count(Outcome.GOAL) >= 95
    assert Outcome.COLLISION not in outcomes


@pytest.mark.parametrize("driver, required", [(RuleBasedDriver(), 19), (RuleBasedDriver(NOISY_DRIVER), 16)])
def test_driving_expert_completes_test_town_routes(driver, required):
    clean = 0
    for route_seed in range(20):
        record = run_episode(DrivingEnvironment(DrivingEpisode("test", 0, route_seed)), driver)
        metrics = driving_episode_metrics(record)
        clean += metrics.success and metrics.infractions["outside_lane"] == 0
    assert clean >= required


def test_driving_expert_drives_up_to_a_red_light_ahead_and_stops_at_its_line():
    """Test-town route 10 starts facing a red light 42 m ahead. The driver accelerates towards it
    and then brakes along its profile (it once crawled there at 0.4 m/s: the hard-brake clause
    applied below the braking profile too), and stops before the line."""
    env = DrivingEnvironment(DrivingEpisode("test", 0, 10, 200.0))
    light = env.next_light(0.0)
    assert light is not None and light[2] == "red" and light[0] - env.start_arclength_m < 45.0
    record = run_episode(env, RuleBasedDriver(), SimulatorConfig(max_steps=100))
    speeds = np.array([s.state[3] for s in record.steps])
    assert speeds[20] > 5.0  # after 2 s
    assert speeds[-1] < 0.5 and not any("red_light" in s.events for s in record.steps)


def test_ipopt_completes_robot_episodes():
    planner = make_planner("ipopt")
    for seed in range(3):
        record = run_episode(RobotEnvironment(generate_robot_episode(seed)),
                             PlannerController(planner, UnicycleFlatnessTracker()))
        assert record.outcome is Outcome.GOAL
        solved = [s for s in record.steps if s.status is SolveStatus.SOLVED]
        assert len(solved) >= 0.9 * len(record.steps)
        assert max(max(s.plan_violations.values()) for s in solved) <= 1e-6


def test_ipopt_completes_driving_episodes():
    planner = make_planner("ipopt")
    # Route 1's first 60 m hold a junction turn (its heading turns by 2 rad); IPOPT replans at every
    # 0.05 s step, 60-120 ms each, so one such route is the test.
    env = DrivingEnvironment(DrivingEpisode("test", 0, 1, route_length_m=60.0))
    record = run_episode(env, PlannerController(planner, VehiclePidTracker()))
    assert record.outcome is Outcome.GOAL, driving_episode_metrics(record)
    assert driving_episode_metrics(record).infractions["collision_layout"] == 0


def test_wrong_lane_start_is_reported_not_crashed():
    env = DrivingEnvironment(DrivingEpisode("train", 0, 3, lateral_offset_m=4.0, start_speed=5.0))
    record = run_episode(env, PlannerController(make_planner("ipopt"), VehiclePidTracker()),
                         SimulatorConfig(max_steps=10))
    first = record.steps[0]
    assert first.status is SolveStatus.INFEASIBLE and first.fallback == "brake"
    assert "wrong_lane" in first.events
    soft = run_episode(DrivingEnvironment(env.episode), PlannerController(make_planner("ipopt-soft"), VehiclePidTracker()),
                       SimulatorConfig(max_steps=40))
    assert soft.steps[0].status is SolveStatus.SOLVED
    assert abs(DrivingEnvironment(env.episode).route.project(soft.final_state[None, :2])[1][0]) < 2.0


class ScriptedPlanner:
    """Fails on the steps listed, otherwise plans 'drive straight at 0.5 m/s'."""

    name = "scripted"
    observation_spec = None  # plans from the NLP parameters alone, like the direct solvers

    def __init__(self, failing_steps):
        self.failing, self.calls = set(failing_steps), 0

    def plan(self, instance, warm_start=None):
        nlp = instance.world.nlp()
        controls = np.tile([0.5, 0.0], (nlp.horizon, 1))
        states = nlp.unroll(instance.initial_state, controls, NUMPY)
        status = SolveStatus.INFEASIBLE if self.calls in self.failing else SolveStatus.SOLVED
        self.calls += 1
        return Plan(states, controls, status)

    def plan_batch(self, instances, warm_starts=None):
        return [self.plan(i) for i in instances]


@pytest.mark.parametrize("policy, expected", [("brake", "brake"), ("keep_previous", "keep_previous")])
def test_failure_policies_are_applied_and_recorded(policy, expected):
    env = RobotEnvironment(generate_robot_episode(0))
    controller = PlannerController(ScriptedPlanner({0, 5, 6}), UnicycleFlatnessTracker(), FailurePolicy(policy))
    record = run_episode(env, controller, SimulatorConfig(max_steps=10))
    fallbacks = [s.fallback for s in record.steps]
    assert fallbacks[0] == "brake"  # nothing to keep at the first step
    assert fallbacks[5] == fallbacks[6] == expected
    assert fallbacks.count(None) == 7
    speeds = [s.control[0] for s in record.steps]
    if policy == "keep_previous":  # keeps accelerating along the last plan
        assert speeds[6] > speeds[4]
    else:  # brakes
        assert speeds[6] < speeds[4]


def test_raise_policy_ends_the_episode_with_planner_error():
    env = RobotEnvironment(generate_robot_episode(0))
    controller = PlannerController(ScriptedPlanner({3}), UnicycleFlatnessTracker(), FailurePolicy.RAISE)
    record = run_episode(env, controller)
    assert record.outcome is Outcome.PLANNER_ERROR and len(record.steps) == 3
    assert "infeasible" in record.info["error"]


def test_same_seed_same_episode():
    a = run_episode(RobotEnvironment(generate_robot_episode(5)), DwaExpert())
    b = run_episode(RobotEnvironment(generate_robot_episode(5)), DwaExpert())
    np.testing.assert_array_equal(a.final_state, b.final_state)
    assert len(a.steps) == len(b.steps)
