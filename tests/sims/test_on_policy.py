"""On-policy data (DAgger): the learner's closed loop executes, the clean expert labels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sims import RobotEnvironment, generate_robot_episode
from sims.datasets import DatasetSpec, _build_arrays, _load_verified, build_dataset, episode_samples
from sims.driver import RuleBasedDriver
from sims.worlds import sim_world
from sims.dwa import DwaExpert
from sims.on_policy import LearnerInTheLoop, OnPolicyEpisodes
from sims.simulator import Decision, run_episode

SPEED = 1.0  # m/s: it hits an obstacle or the arena's edge within seconds
ON_POLICY = OnPolicyEpisodes("sl", "0123456789abcdef0123", n_episodes=2)


class Stander:
    """A learner that is known to get stuck: it brakes to a standstill and stays there."""

    name = "stander"

    def reset(self, env) -> None:
        pass

    def act(self, env, state, previous_control, time_s) -> Decision:
        return Decision(np.zeros(2))


class Creeper:
    """A learner that is known to fail: it drives straight ahead, whatever it sees."""

    name = "creeper"

    def reset(self, env) -> None:
        pass

    def act(self, env, state, previous_control, time_s) -> Decision:
        return Decision(np.array([SPEED, 0.0]))


def _robot(seed: int = 3) -> RobotEnvironment:
    return RobotEnvironment(generate_robot_episode(seed))


def test_the_learner_executes_and_the_expert_is_kept_before_every_step():
    driver = LearnerInTheLoop(DwaExpert(), Creeper(), expert_share=0.0, seed=0)
    record = run_episode(_robot(), driver)
    alone = run_episode(_robot(), Creeper())  # the same episode as the learner's own closed loop
    assert record.outcome is alone.outcome
    np.testing.assert_array_equal([s.control for s in record.steps], [s.control for s in alone.steps])
    assert len(driver.snapshots) == len(record.steps)


def test_the_expert_share_mixes_per_step_and_is_seeded():
    controls = []
    for seed in (0, 0, 1):
        driver = LearnerInTheLoop(DwaExpert(), Creeper(), expert_share=0.5, seed=seed)
        record = run_episode(_robot(), driver)
        controls.append(np.array([s.control for s in record.steps[:80]]))
    np.testing.assert_array_equal(controls[0], controls[1])
    creeping = np.array([s.control for s in run_episode(_robot(), Creeper()).steps[:80]])
    assert not np.array_equal(controls[0], creeping)  # the expert's steps moved it
    assert not np.array_equal(controls[0], np.array([s.control for s in run_episode(_robot(), DwaExpert()).steps[:80]]))
    assert not np.array_equal(controls[0], controls[2])


def test_a_learner_that_is_the_expert_gives_the_expert_labels(tmp_path):
    """Known answer: when the learner is the (deterministic) expert itself, every on-policy label
    is the executed future of the expert's own episode, which the expert episode holds."""
    spec = DatasetSpec("robot", n_episodes=1, seed=2, sample_every=4, on_policy=ON_POLICY)
    on_policy, _ = episode_samples(spec, 1, learner=lambda episodes: DwaExpert())
    expert, _ = episode_samples(dataclasses.replace(spec, n_episodes=2, on_policy=None), 1)
    assert on_policy is not None and expert is not None and len(on_policy["parameters"]) > len(expert["parameters"])
    shared = len(expert["parameters"])  # the on-policy episode labels its last H·dt too
    np.testing.assert_array_equal(on_policy["parameters"][:shared], expert["parameters"])
    np.testing.assert_allclose(on_policy["targets"][:shared], expert["targets"], atol=1e-12)


def test_a_failing_learner_keeps_its_states_with_expert_labels(tmp_path):
    # Few samples: the creeper's episode runs to its time limit (900 steps), each label is a roll-out.
    spec = DatasetSpec("robot", n_episodes=1, seed=2, sample_every=30, on_policy=ON_POLICY)
    samples, _ = episode_samples(spec, 1, learner=lambda episodes: Creeper())
    assert samples is not None
    nlp = _robot().world.nlp()
    states, controls = nlp.variables.split(samples["targets"])
    initial = samples["parameters"][:, nlp.parameters.slice("initial_state")]
    np.testing.assert_allclose(states[:, 0], initial, atol=1e-12)  # each label starts where the learner was
    assert not np.allclose(controls[:, 0], [SPEED, 0.0])  # and is the expert's, not the creeper's


def test_a_stuck_learners_repeated_sample_is_kept_once():
    """The stander stops within a few steps and then yields the same p and measurement at every
    sampled step until the time limit; with drop_repeats each such run of samples is kept once."""
    spec = DatasetSpec("robot", n_episodes=1, seed=2, sample_every=30, on_policy=ON_POLICY)
    every, _ = episode_samples(spec, 1, learner=lambda episodes: Stander())
    dropping = dataclasses.replace(spec, on_policy=dataclasses.replace(ON_POLICY, drop_repeats=True))
    distinct, _ = episode_samples(dropping, 1, learner=lambda episodes: Stander())
    assert every is not None and distinct is not None
    repeats = [np.allclose(a, b, rtol=0, atol=1e-6) and np.allclose(c, d, rtol=0, atol=1e-6)
               for a, b, c, d in zip(every["parameters"][1:], every["parameters"][:-1],
                                     every["measurements"][1:], every["measurements"][:-1])]
    assert sum(repeats) >= 5  # stuck until the episode ends
    assert len(distinct["parameters"]) == len(every["parameters"]) - sum(repeats)
    kept = [0] + [i + 1 for i, repeat in enumerate(repeats) if not repeat]
    for name in ("parameters", "measurements", "targets", "time_s"):
        np.testing.assert_array_equal(distinct[name], every[name][kept])  # the same samples, less the repeats
    # A moving learner repeats nothing: the creeper's samples are all kept.
    creeping = [episode_samples(s, 1, learner=lambda episodes: Creeper())[0] for s in (spec, dropping)]
    np.testing.assert_array_equal(creeping[0]["parameters"], creeping[1]["parameters"])


def test_a_data_set_with_on_policy_episodes_holds_both(tmp_path):
    spec = DatasetSpec("robot", n_episodes=3, seed=1, sample_every=30, on_policy=ON_POLICY)
    splits = build_dataset(spec, tmp_path, learner=lambda episodes: Creeper())
    episodes = np.unique(np.concatenate([s.episodes for s in (splits.train, splits.validation, splits.test)]))
    assert set(episodes) == {0, 1, 2, 3, 4}
    assert build_dataset(spec, tmp_path).cache_hit  # once cached, loading it needs no learner
    with pytest.raises(ValueError, match="DatasetSpec.on_policy"):  # building one does
        build_dataset(dataclasses.replace(spec, n_episodes=1, seed=4), tmp_path)


def test_on_policy_episodes_are_keyed_only_when_set_and_checked():
    plain = DatasetSpec("driving", n_episodes=2)
    assert DatasetSpec("driving", n_episodes=2, on_policy=None).key() == plain.key()
    keyed = DatasetSpec("driving", n_episodes=2, on_policy=ON_POLICY).key()
    other_model = dataclasses.replace(ON_POLICY, model_key="ffffffffffffffffffff")
    assert len({plain.key(), keyed, DatasetSpec("driving", n_episodes=2, on_policy=other_model).key()}) == 3
    assert DatasetSpec("driving", n_episodes=2, on_policy=ON_POLICY).total_episodes == 4
    # drop_repeats (and previous_rounds) came after format 4: off (empty), they leave the key as it
    # was without them; pinned at the driving world's stop-line revision 1 and the vehicle
    # tracker's revision 1 (34728257d9311eceed33 at tracker revision 0; before the fields existed,
    # cddfb285a350181c1c29 at stop-line revision 0).
    assert keyed == "8691121298a6854140a7"
    dropping = DatasetSpec("driving", n_episodes=2, on_policy=dataclasses.replace(ON_POLICY, drop_repeats=True))
    assert dropping.key() != keyed
    for field, value in (("n_episodes", 0), ("expert_share", 1.0), ("expert_share", -0.1), ("model_key", ""),
                         ("method", ""), ("drop_repeats", 1)):
        with pytest.raises(ValueError, match=f"OnPolicyEpisodes.{field}"):
            dataclasses.replace(ON_POLICY, **{field: value})


def test_on_policy_data_are_keyed_by_the_worlds_tracker(monkeypatch):
    # The learner's roll-outs go through the world's tracker: another tracker makes other data.
    from sims.driving_suite import DrivingSim
    from sims.trackers import VehiclePidTracker

    expert_only, on_policy = DatasetSpec("driving", n_episodes=2), DatasetSpec("driving", n_episodes=2,
                                                                              on_policy=ON_POLICY)
    before = (expert_only.key(), on_policy.key())
    monkeypatch.setattr(DrivingSim, "tracker", lambda self: VehiclePidTracker(lookahead_min_m=4.0))
    assert expert_only.key() == before[0] and on_policy.key() != before[1]


def test_the_driving_labeller_is_the_driver_without_its_noise():
    spec = DatasetSpec("driving", n_episodes=2)
    assert spec.episode_config.driver.acceleration_noise > 0  # the demonstrations' driver is noisy
    labeller = sim_world("driving").label_expert(spec, 1)
    assert isinstance(labeller, RuleBasedDriver)
    assert (labeller.config.acceleration_noise, labeller.config.steering_noise) == (0.0, 0.0)


def test_a_later_dagger_round_aggregates_the_earlier_ones_and_is_keyed_by_them():
    second = dataclasses.replace(ON_POLICY, model_key="fedcba9876543210fedc", n_episodes=3)
    spec = DatasetSpec("robot", n_episodes=2, on_policy=second, previous_rounds=[ON_POLICY])
    assert spec.previous_rounds == (ON_POLICY,) and spec.rounds == (ON_POLICY, second)  # lists become tuples
    assert spec.total_episodes == 7
    assert [spec.round_of(i) for i in range(7)] == [None, None, ON_POLICY, ON_POLICY, second, second, second]
    with pytest.raises(ValueError, match="past the data set"):
        spec.round_of(7)
    assert spec.predecessor == DatasetSpec("robot", n_episodes=2, on_policy=ON_POLICY)
    assert spec.predecessor.predecessor == DatasetSpec("robot", n_episodes=2) and spec.predecessor.predecessor.predecessor is None
    keys = {spec.key(), spec.predecessor.key(), dataclasses.replace(spec, previous_rounds=[second]).key()}
    assert len(keys) == 3  # every round's model keys the data set
    assert DatasetSpec("robot", n_episodes=2, on_policy=ON_POLICY, previous_rounds=()).key() == spec.predecessor.key()
    with pytest.raises(ValueError, match="DatasetSpec.previous_rounds"):
        DatasetSpec("robot", n_episodes=2, previous_rounds=(ON_POLICY,))
    with pytest.raises(ValueError, match="DatasetSpec.previous_rounds"):
        DatasetSpec("robot", n_episodes=2, on_policy=second, previous_rounds=("ON_POLICY",))


def test_a_data_set_extends_its_cached_predecessor_to_the_same_arrays_as_built_whole(tmp_path):
    """Fast path against reference: round 2 built on the cached expert set and round 1 (only its
    own episodes rolled out) equals the same spec built from nothing; each round its own learner."""
    learners = {"creeper": Creeper, "stander": Stander}
    first = OnPolicyEpisodes("creeper", "0123456789abcdef0123", n_episodes=1)
    second = OnPolicyEpisodes("stander", "fedcba9876543210fedc", n_episodes=2)
    spec = DatasetSpec("robot", n_episodes=2, seed=1, sample_every=30, on_policy=second, previous_rounds=(first,))
    episodes_run: list[int] = []

    def counting(run, indices):
        episodes_run.extend(indices)
        return [run(i) for i in indices]

    build_dataset(spec.predecessor, tmp_path / "extended", learner=lambda r: learners[r.method]())
    extended = build_dataset(spec, tmp_path / "extended", map_episodes=counting, learner=lambda r: learners[r.method]())
    assert episodes_run == [3, 4]  # only the newest round's episodes
    assert not extended.cache_hit
    whole = _build_arrays(spec, None, None, lambda r: learners[r.method]())  # every episode rolled out here
    stored = _load_verified(tmp_path / "extended", extended.key, "robot")
    assert stored is not None and stored.keys() == whole.keys()
    for name, values in whole.items():  # samples, episode ids and the robot's per-episode obstacles
        np.testing.assert_array_equal(stored[name], values)
    assert set(np.unique(whole["episode"])) == {0, 1, 2, 3, 4}
    assert build_dataset(spec, tmp_path / "extended").cache_hit
