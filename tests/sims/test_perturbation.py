"""DART-style collection: perturbed execution, and labels from the clean expert's roll-out."""

from __future__ import annotations

import numpy as np
import pytest

from sims import DrivingEnvironment, RobotEnvironment, generate_robot_episode
from sims.datasets import DatasetSpec, build_dataset
from sims.driver import NOISY_DRIVER, RuleBasedDriver
from sims.driving_suite import DrivingDataEpisodes, data_route
from sims.dwa import DwaExpert
from sims.geometry import project_on_polyline
from sims.perturbation import ControlPerturbation, LabelSource, PerturbedExpert, expert_future
from sims.simulator import Decision, SimulatorConfig, advance, run_episode


def _robot(seed: int = 3) -> RobotEnvironment:
    return RobotEnvironment(generate_robot_episode(seed))


def test_clean_future_replays_the_recorded_expert():
    """Without noise the clean expert's roll-out from a recorded state is the recorded future."""
    env = _robot()
    expert = PerturbedExpert(DwaExpert(), ControlPerturbation(), seed=0)
    record = run_episode(env, expert)
    states = np.array([s.state for s in record.steps])
    controls = np.array([s.control for s in record.steps])
    for i in (0, 7, 40):
        future_states, future_controls = expert_future(env, expert.snapshots[i], states[i],
                                                       controls[i - 1] if i else env.initial_control(),
                                                       i * env.sim_dt, 30, SimulatorConfig().integration_dt)
        np.testing.assert_allclose(future_states, states[i:i + 31], atol=1e-12)
        np.testing.assert_allclose(future_controls, controls[i:i + 30], atol=1e-12)


def test_expert_future_leaves_environment_and_expert_alone():
    env, dwa = _robot(), DwaExpert()
    before = dict(vars(dwa))
    expert_future(env, dwa, env.initial_state(), env.initial_control(), 0.0, 25, 0.025)
    assert vars(dwa) == before


def test_perturbation_moves_the_executed_control_and_is_seeded():
    perturbation = ControlPerturbation((0.05, 0.05), time_constant_s=0.5)
    runs = []
    for seed in (0, 0, 1):
        env = _robot()
        expert = PerturbedExpert(DwaExpert(), perturbation, seed=seed)
        runs.append(np.array([s.state for s in run_episode(env, expert).steps[:60]]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    clean = np.array([s.state for s in run_episode(_robot(), DwaExpert()).steps[:60]])
    assert np.max(np.abs(runs[0] - clean)) > 1e-3


def test_dart_labels_differ_from_the_executed_future(tmp_path):
    data = {labels: build_dataset(DatasetSpec("robot", n_episodes=3, seed=1, sample_every=5,
                                              perturbation=ControlPerturbation((0.05, 0.05), labels=labels)),
                                  tmp_path)
            for labels in LabelSource}
    executed, expert = data[LabelSource.EXECUTED].train, data[LabelSource.EXPERT].train
    # The same perturbed roll-outs (same states and parameters), other futures as labels.
    np.testing.assert_array_equal(executed.parameters, expert.parameters)
    np.testing.assert_array_equal(executed.targets[:, :3], expert.targets[:, :3])  # x_0 is the reached state
    assert not np.allclose(executed.targets, expert.targets)


def test_bad_perturbations_are_refused():
    with pytest.raises(ValueError, match="control_std"):
        ControlPerturbation((-0.1, 0.0))
    with pytest.raises(ValueError, match="time_constant_s"):
        ControlPerturbation((0.1, 0.1), time_constant_s=0.0)
    with pytest.raises(ValueError, match="labels|LabelSource|valid"):
        ControlPerturbation((0.1, 0.1), labels="sometimes")
    with pytest.raises(ValueError, match="perturbation"):
        DatasetSpec("driving", n_episodes=1, episode_config=DrivingDataEpisodes(driver=NOISY_DRIVER),
                    perturbation=ControlPerturbation((0.5, 0.02)))
    env = _robot()
    expert = PerturbedExpert(DwaExpert(), ControlPerturbation((0.1, 0.1, 0.1)), seed=0)
    with pytest.raises(ValueError, match="control_std"):
        expert.act(env, env.initial_state(), env.initial_control(), 0.0)


def test_tail_labels_extend_the_episode_and_keep_the_rest(tmp_path):
    """With label_tail the last H·dt of an episode gets samples too (the clean expert continued past
    the goal); the other samples and labels are those of the plain data set."""
    plain = build_dataset(DatasetSpec("robot", n_episodes=3, seed=1, sample_every=4), tmp_path)
    tail = build_dataset(DatasetSpec("robot", n_episodes=3, seed=1, sample_every=4, label_tail=True), tmp_path)
    for a, b in ((plain.train, tail.train), (plain.validation, tail.validation)):
        assert len(b) > len(a)
        shared = np.isin(b.parameters, a.parameters).all(axis=1)
        np.testing.assert_array_equal(b.parameters[shared], a.parameters)
        np.testing.assert_allclose(b.targets[shared], a.targets, atol=1e-12)
    # Every label starts at the state its sample acted on.
    nlp = RobotEnvironment(generate_robot_episode(0)).world.nlp()
    states, _ = nlp.variables.split(tail.train.targets)
    initial = tail.train.parameters[:, nlp.parameters.slice("initial_state")]
    np.testing.assert_allclose(states[:, 0], initial, atol=1e-12)


def test_start_spread_spawns_off_centre_within_its_bounds_and_is_seeded():
    """A driving data set's cars start within ±start_spread of the lane centre (drawn from the
    spec's seed and the route's index), and the driver brings them back to the centre."""
    spec = DatasetSpec("driving", n_episodes=8, seed=3, episode_config=DrivingDataEpisodes(start_spread=(1.0, 0.2)))
    episodes = [data_route(spec, i) for i in range(8)]
    offsets = np.array([(e.lateral_offset_m, e.heading_offset_rad) for e in episodes])
    assert np.all(np.abs(offsets[:, 0]) <= 1.0) and np.all(np.abs(offsets[:, 1]) <= 0.2)
    assert np.ptp(offsets[:, 0]) > 0.5  # one draw per route, not one for all
    np.testing.assert_array_equal(offsets, [(e.lateral_offset_m, e.heading_offset_rad)
                                            for e in (data_route(spec, i) for i in range(8))])
    plain = data_route(DatasetSpec("driving", n_episodes=8, seed=3), 0)
    assert (plain.lateral_offset_m, plain.heading_offset_rad) == (0.0, 0.0)

    episode = episodes[int(np.argmax(np.abs(offsets[:, 0])))]
    env = DrivingEnvironment(episode)
    record = run_episode(env, RuleBasedDriver(), SimulatorConfig(max_steps=150))
    states = np.array([step.state[:2] for step in record.steps])
    _, lateral = project_on_polyline(states, env.route.centreline)
    assert abs(lateral[0] - episode.lateral_offset_m) < 1e-6
    assert abs(lateral[-1]) < 0.2 * abs(lateral[0])  # driven back within 15 s

def test_start_spread_is_keyed_only_when_set_and_checked():
    plain = DatasetSpec("driving", n_episodes=2)
    spread = lambda *values: DrivingDataEpisodes(start_spread=values)  # noqa: E731
    assert DatasetSpec("driving", n_episodes=2, episode_config=spread(0.0, 0.0)).key() == plain.key()
    assert DatasetSpec("driving", n_episodes=2, episode_config=spread(0.5, 0.0)).key() != plain.key()
    with pytest.raises(ValueError, match="start_spread"):
        spread(-1.0, 0.1)
    # Another world's configuration is refused by name (the robot's starts are its own).
    with pytest.raises(ValueError, match="episode_config.*RobotEpisodeConfig"):
        DatasetSpec("robot", n_episodes=2, episode_config=spread(0.5, 0.1))


class _BrakeAfter:
    """Accelerates at 2 m/s^2, then brakes at 4 m/s^2 from ``brake_at_s`` on, standstill included."""

    def __init__(self, brake_at_s: float):
        self.brake_at_s = brake_at_s

    def reset(self, env) -> None:
        pass

    def act(self, env, state, previous_control, time_s):
        return Decision(np.array([2.0 if time_s < self.brake_at_s else -4.0, 0.0]))


def test_a_brake_held_at_a_standstill_takes_no_effect():
    """The car's brakes stop it and do not reverse it: a braking that would pass 0 within the step
    is the deceleration that ends it at rest, and 0 at a standstill. The simulator integrates that,
    so a stopped car holding its brake stays put (it crept back |a| * 0.05 m/s before), and the
    labels hold it, so the NLP's dynamics (v' = a, no such stop) reproduce the labelled speeds."""
    env = DrivingEnvironment(data_route(DatasetSpec("driving", n_episodes=1), 0))
    dt = env.sim_dt
    np.testing.assert_array_equal(env.effective_control(np.array([0, 0, 0, 0.3]), np.array([-2.0, 0.1])),
                                  [-2.0, 0.1])  # not stopped within the step
    np.testing.assert_allclose(env.effective_control(np.array([0, 0, 0, 0.3]), np.array([-8.0, 0.1])), [-0.3 / dt, 0.1])
    np.testing.assert_array_equal(env.effective_control(np.array([0, 0, 0, 0.0]), np.array([-8.0, 0.1])), [0.0, 0.1])
    standing = np.array([1.0, 2.0, 0.3, 0.0])
    for _ in range(50):
        standing = advance(env, standing, np.array([-1.5, 0.0]), SimulatorConfig().integration_dt)
    np.testing.assert_array_equal(standing, [1.0, 2.0, 0.3, 0.0])
    states, controls = expert_future(env, _BrakeAfter(1.05), env.initial_state(), env.initial_control(), 0.0, 30,
                                     SimulatorConfig().integration_dt)
    assert states[-1, 3] == 0.0 and np.all(states[:, 3] >= 0.0)
    heading = states[0, 2]
    along = (states[:, 0] - states[0, 0]) * np.cos(heading) + (states[:, 1] - states[0, 1]) * np.sin(heading)
    assert np.all(np.diff(along) >= -1e-12)  # never backwards, braking to rest included
    stopped = np.flatnonzero(states[:-1, 3] == 0.0)
    stopped = stopped[stopped > 5]  # after the start, once the brake has stopped it
    assert stopped.size > 5 and np.all(controls[stopped, 0] == 0.0)
    assert np.min(controls[:, 0]) >= -4.0 and np.any(controls[:, 0] == -4.0)  # the braking before the stop
    speeds = states[0, 3] + np.concatenate([[0.0], np.cumsum(controls[:, 0] * dt)])  # v' = a, the NLP's model
    np.testing.assert_allclose(speeds, states[:, 3], atol=1e-9)
    assert RobotEnvironment(generate_robot_episode(0)).effective_control(
        np.zeros(5), np.array([-0.5, 0.2])).tolist() == [-0.5, 0.2]  # no settling: unchanged
