"""studies.tools.diagnose: its flags change exactly one thing against the default profile; it and
studies.tools.train refuse bad flags with one line and exit 2."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sims.datasets import build_dataset
from sims.on_policy import OnPolicyEpisodes
from sims.perturbation import LabelSource
import studies.tools.diagnose as diagnose
from studies.framework.episodes import learner_factory
from studies.framework.judging import scenarios
from studies.framework.models import trained_model
from studies.framework.profiles import DaggerStage, training_setup
from studies.tools.diagnose import build_parser, main, setup_of
from studies.tools.train import main as train_main


def _setup(*argv: str, method: str = "sl"):
    return setup_of(build_parser().parse_args(["--world", "driving", *argv]), method)


def test_without_flags_it_is_the_default_profile():
    assert _setup() == training_setup("driving", "sl", "default", 0)


def test_each_flag_changes_its_field_only():
    base = training_setup("driving", "dcil", "default", 0)
    changed = _setup("--episodes", "120", "--sample-every", "5", "--label-tail", "on", method="dcil")
    assert (changed.dataset.n_episodes, changed.dataset.sample_every, changed.dataset.label_tail) == (120, 5, True)
    assert changed.training == base.training
    assert _setup("--measurement-inputs", "0,4").training.measurement_inputs == (0, 4)
    assert _setup("--measurement-inputs", "all").training.measurement_inputs is None
    dart = _setup("--dart", "0.8", "0.04", "--driver-noise", "0", "0").dataset
    assert dart.perturbation.control_std == (0.8, 0.04) and dart.perturbation.labels is LabelSource.EXPERT
    assert (dart.episode_config.driver.acceleration_noise, dart.episode_config.driver.steering_noise) == (0.0, 0.0)
    assert base.dagger == DaggerStage(60, rounds=2)  # the driving default's
    assert _setup("--dagger", "0").dagger is None and _setup("--dagger", "30").dagger == DaggerStage(30, rounds=2)
    assert _setup("--dagger-expert-share", "0.2").dagger == DaggerStage(60, expert_share=0.2, rounds=2)
    assert _setup("--dagger-drop-repeats", "on").dagger == DaggerStage(60, drop_repeats=True, rounds=2)
    assert _setup("--dagger-drop-repeats", "off").dagger == DaggerStage(60, rounds=2)
    assert _setup("--dagger-rounds", "1").dagger == DaggerStage(60)
    assert _setup("--control-weights", "1,1", method="dcil").training.loss.control_weights == (1.0, 1.0)
    assert _setup(method="dcil").training.loss.control_weights == (1.0, 250.0)  # the driving world's


def test_scenarios_are_test_town_routes():
    starts = scenarios(build_parser().parse_args(["--world", "driving", "--scenarios", "3"]))
    assert [(s.seed, s.start.town_seed, s.start.route_length_m) for s in starts] == [(0, 0, 200.0), (1, 1, 200.0), (2, 0, 200.0)]


@pytest.mark.parametrize("argv, field", [(["--world", "boat"], "--world"), ([], "--world"),
                                         (["--world", "driving", "--measurement-inputs", "x"], "--measurement-inputs"),
                                         (["--world", "driving", "--dart", "0.8", "0.04"], "perturbation"),
                                         (["--world", "robot", "--scenarios", "0"], "--scenarios"),
                                         (["--world", "robot", "--dagger", "-1"], "--dagger"),
                                         (["--world", "robot", "--dagger", "4", "--dagger-expert-share", "1"],
                                          "--dagger-expert-share"),
                                         # the smoke profile has no DAgger stage to give a share
                                         (["--world", "robot", "--profile", "smoke", "--dagger-expert-share", "0.5"],
                                          "--dagger-expert-share"),
                                         (["--world", "robot", "--profile", "smoke", "--dagger-drop-repeats", "on"],
                                          "--dagger-drop-repeats"),
                                         (["--world", "robot", "--profile", "smoke", "--dagger-rounds", "2"],
                                          "--dagger-rounds"),
                                         (["--world", "driving", "--dagger-rounds", "0"], "--dagger-rounds"),
                                         (["--world", "driving", "--methods", "dcil", "--dagger-driver", "sl"],
                                          "--dagger-driver"),
                                         (["--world", "robot", "--profile", "smoke", "--methods", "sl",
                                           "--dagger-driver", "sl"], "--dagger-driver"),
                                         # the driving world's episode fields, asked of the robot's data
                                         (["--world", "robot", "--route-length", "50"], "--route-length"),
                                         (["--world", "robot", "--start-spread", "1", "0.1"], "--start-spread"),
                                         (["--world", "driving", "--start-spread", "-1", "0.1"], "start_spread")])
def test_bad_flags_are_one_line_and_exit_2(argv, field, capsys):
    # A DART perturbation beside the driver's own noise is refused by DatasetSpec, naming the field.
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and field in err


@pytest.mark.parametrize("argv, field", [([], "--world"), (["--world", "boat", "--method", "dcil", "--out", "x"], "--world"),
                                         (["--world", "robot", "--method", "dcil", "--out", "x", "--seed", "one"], "--seed")])
def test_studies_train_bad_flags_are_one_line_and_exit_2(argv, field, capsys):
    assert train_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and field in err


def test_dagger_episodes_are_driven_by_the_trained_model_from_the_cache(study_cache):
    setup = training_setup("robot", "sl", "smoke", 0)
    model = trained_model(setup, study_cache)
    learner = learner_factory(study_cache, "robot", None)
    on_policy = OnPolicyEpisodes("sl", model.key, n_episodes=1)
    assert learner(on_policy).planner.name == "sl"
    spec = dataclasses.replace(setup.dataset, sample_every=40, on_policy=on_policy)
    splits = build_dataset(spec, study_cache, learner=learner)
    episodes = np.concatenate([split.episodes for split in (splits.train, splits.validation, splits.test)])
    assert spec.n_episodes in episodes  # the learner's episode is in the data set
    with pytest.raises(ValueError, match="no 'sl' model"):
        learner(dataclasses.replace(on_policy, model_key="0" * 20))


def test_dagger_rounds_end_to_end_on_the_smoke_sizes(tmp_path, study_cache):
    # Round k's model drives round k+1's episodes; each round's data set is its predecessor's plus
    # the new episodes, and every stage's model is judged on the same scenario.
    out = tmp_path / "diagnose.json"
    assert main(["--world", "driving", "--profile", "smoke", "--methods", "sl", "--dagger", "1",
                 "--dagger-rounds", "2", "--scenarios", "1", "--eval-route-length", "30", "--time-limit", "4",
                 "--workers", "1", "--cache", str(study_cache), "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    labels = ["sl", "sl/dagger", "sl/dagger2"]
    assert list(document["models"]) == labels == list(document["logs"]) == list(document["datasets"])
    assert sorted(document["rows"]) == ["expert", *labels] and all(len(document["rows"][label]) == 1 for label in labels)
    assert document["models"]["sl"] == trained_model(training_setup("driving", "sl", "smoke", 0), study_cache).key
    assert len(set(document["models"].values())) == 3 and len({d["key"] for d in document["datasets"].values()}) == 3
    samples = [document["datasets"][label]["train"] + document["datasets"][label]["validation"] for label in labels]
    assert samples[0] < samples[1] < samples[2]  # each round adds its driven episode's samples
    smoke = dataclasses.replace(training_setup("driving", "sl", "smoke", 0), dagger=DaggerStage(1, rounds=2))
    second = smoke.dagger_round([document["models"]["sl"], document["models"]["sl/dagger"]])
    assert second.dataset.key() == document["datasets"]["sl/dagger2"]["key"]  # driven by round 1's model


def test_dagger_sets_the_round_size_alone(monkeypatch):
    profile = dataclasses.replace(training_setup("driving", "sl", "default", 0),
                                  dagger=DaggerStage(60, expert_share=0.3, drop_repeats=True, rounds=3))
    monkeypatch.setattr(diagnose, "training_setup", lambda *args, **kwargs: profile)
    assert _setup("--dagger", "30").dagger == DaggerStage(30, expert_share=0.3, drop_repeats=True, rounds=3)
    assert _setup("--dagger", "0").dagger is None
    monkeypatch.setattr(diagnose, "training_setup", lambda *args, **kwargs: profile.first_stage)
    assert _setup("--dagger", "5").dagger == DaggerStage(5)  # a profile without DAgger: one round


def test_judge_runs_a_documents_models_again_without_training(tmp_path, study_cache, capsys):
    first = tmp_path / "first.json"
    flags = ["--world", "robot", "--scenarios", "1", "--time-limit", "2", "--workers", "1", "--cache", str(study_cache)]
    assert main([*flags, "--profile", "smoke", "--methods", "il", "--seed", "1", "--out", str(first)]) == 0
    earlier = json.loads(first.read_text())
    capsys.readouterr()
    again = tmp_path / "again.json"
    assert main([*flags, "--judge", str(first), "--out", str(again)]) == 0
    assert not any(line.startswith(("data", "training")) for line in capsys.readouterr().out.splitlines())
    document = json.loads(again.read_text())
    assert document["models"] == earlier["models"] and document["logs"] == earlier["logs"]
    assert document["judged_from"]["flags"]["profile"] == "smoke"
    assert (document["flags"]["seed"], document["flags"]["methods"]) == (1, ["il"])  # the models', for compare
    assert document["rows"] == earlier["rows"]  # the same code and scenarios: the same episodes
    # Bad input: one line naming --judge, exit 2.
    for argv, field in ((["--judge", str(tmp_path / "missing.json")], "--judge"),
                        (["--judge", str(first), "--epochs", "3"], "--epochs")):
        assert main([*flags, *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and field in err
    gone = json.loads(first.read_text())
    gone["models"]["il"] = "0" * 20
    (tmp_path / "gone.json").write_text(json.dumps(gone))
    assert main([*flags, "--judge", str(tmp_path / "gone.json")]) == 2 and "no 'il' model" in capsys.readouterr().err
    wrong_world = dict(gone, flags=dict(gone["flags"], world="driving"))
    (tmp_path / "driving.json").write_text(json.dumps(wrong_world))
    assert main([*flags, "--judge", str(tmp_path / "driving.json")]) == 2 and "--world" in capsys.readouterr().err
