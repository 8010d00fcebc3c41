"""A profile's DAgger stage: the studies, studies.tools.train and the dry run train it after the first
model, on the first model's own on-policy episodes."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sims.datasets import build_dataset
from studies.framework.estimate import TrainingEstimator
from studies.framework.models import trained_model
from studies.framework.profiles import DaggerStage, training_setup
from studies.framework.runner import StudyRun, StudyOptions
from studies.tools.train import main as train_main
from studies.worlds.robot import RobotStudy


@pytest.fixture
def smoke_with_dagger(monkeypatch):
    """The robot smoke profile with a one-episode DAgger stage."""
    sizes = dict(RobotStudy.sizes)
    sizes["smoke"] = dataclasses.replace(sizes["smoke"], dagger_episodes=1)
    monkeypatch.setattr(RobotStudy, "sizes", sizes)


def test_the_dagger_stage_drives_on_the_first_stages_model():
    setup = dataclasses.replace(training_setup("robot", "sl", "smoke"), dagger=DaggerStage(2, expert_share=0.25))
    assert setup.first_stage.dagger is None and setup.first_stage.dataset == setup.dataset
    stage = setup.dagger_round(["abc123"])
    assert setup.dagger_rounds == 1 and setup.first_stage.dagger_rounds == 0 and stage.dataset.previous_rounds == ()
    assert stage.dagger is None and stage.training == setup.training
    on_policy = stage.dataset.on_policy
    assert (on_policy.method, on_policy.model_key, on_policy.n_episodes, on_policy.expert_share) == ("sl", "abc123", 2, 0.25)
    shared = setup.dagger_round(["def456"], driver="il").dataset.on_policy  # another method's model drives
    assert (shared.method, shared.model_key) == ("il", "def456")
    with pytest.raises(ValueError, match="no DAgger stage"):
        setup.first_stage.dagger_round(["abc123"])
    assert setup.dagger_round(["abc123"]).dataset.on_policy.drop_repeats is False
    dropping = dataclasses.replace(setup, dagger=DaggerStage(2, drop_repeats=True)).dagger_round(["abc123"])
    assert dropping.dataset.on_policy.drop_repeats is True
    for bad in ({"episodes": 0}, {"episodes": 1, "expert_share": 1.0}, {"episodes": 1, "drop_repeats": "yes"},
                {"episodes": 1, "rounds": 0}, {"episodes": 1, "rounds": True}):
        with pytest.raises(ValueError, match="DaggerStage"):
            DaggerStage(**bad)


def test_a_study_trains_the_dagger_stage_after_the_first(smoke_with_dagger, study_cache, tmp_path):
    options = StudyOptions("closed_loop", "smoke", tmp_path, (0,), "serial", None, None, "cpu", study_cache, False)
    setup = training_setup("robot", "sl", "smoke")
    assert setup.dagger == DaggerStage(1)
    [model] = StudyRun(options).train([setup])
    first = trained_model(setup.first_stage, study_cache)  # a cache hit: the study trained it
    assert first.cache_hit and model.key != first.key
    stage = setup.dagger_round([first.key])
    stage_model = trained_model(stage, study_cache)
    assert stage_model.cache_hit and stage_model.key == model.key  # the study trained it, not this line
    splits = build_dataset(stage.dataset, study_cache)  # the study built it
    expert = build_dataset(setup.dataset, study_cache)
    assert len(splits.train) + len(splits.validation) > len(expert.train) + len(expert.validation)


def test_studies_train_trains_both_stages(smoke_with_dagger, study_cache, tmp_path, capsys):
    assert train_main(["--world", "robot", "--method", "sl", "--profile", "smoke", "--out", str(tmp_path),
                       "--cache", str(study_cache), "--quiet"]) == 0
    assert "after 1 DAgger round" in capsys.readouterr().out
    log = json.loads((tmp_path / "sl.log.json").read_text())
    setup = training_setup("robot", "sl", "smoke")
    first = trained_model(setup.first_stage, study_cache)
    assert log["stages"] == [first.key, log["model_key"]]
    second = trained_model(setup.dagger_round([first.key]), study_cache)
    assert second.cache_hit and log["model_key"] == second.key


def test_the_dry_run_estimates_the_dagger_stage_from_the_episodes_it_adds(smoke_with_dagger, study_cache):
    setup = training_setup("robot", "sl", "smoke")
    expert, dagger = TrainingEstimator(study_cache).estimates(setup)
    assert (expert.stage, dagger.stage) == ("expert", "dagger")
    episodes = setup.dataset.n_episodes
    assert dagger.train_samples == round(expert.train_samples * (episodes + 1) / episodes)
    assert dagger.epoch_s / dagger.train_samples == pytest.approx(expert.epoch_s / expert.train_samples)


def test_a_second_round_is_driven_by_the_first_rounds_model_and_keeps_its_episodes():
    setup = dataclasses.replace(training_setup("robot", "sl", "smoke"), dagger=DaggerStage(2, rounds=2))
    first, second = setup.dagger_round(["abc123"]), setup.dagger_round(["abc123", "def456"])
    assert second.dataset.predecessor == first.dataset  # round 2 aggregates round 1's data
    assert [r.model_key for r in second.dataset.rounds] == ["abc123", "def456"]
    assert second.dataset.total_episodes == setup.dataset.n_episodes + 4
    for keys in ([], ["a", "b", "c"]):
        with pytest.raises(ValueError, match="dagger_round"):
            setup.dagger_round(keys)


@pytest.fixture
def smoke_with_two_rounds(monkeypatch):
    """The robot smoke profile with two one-episode DAgger rounds."""
    sizes = dict(RobotStudy.sizes)
    sizes["smoke"] = dataclasses.replace(sizes["smoke"], dagger_episodes=1, dagger_rounds=2)
    monkeypatch.setattr(RobotStudy, "sizes", sizes)


def test_studies_train_trains_every_round_each_on_the_model_before(smoke_with_two_rounds, study_cache, tmp_path,
                                                                     capsys):
    assert train_main(["--world", "robot", "--method", "sl", "--profile", "smoke", "--out", str(tmp_path),
                       "--cache", str(study_cache), "--quiet"]) == 0
    assert "after 2 DAgger rounds" in capsys.readouterr().out
    log = json.loads((tmp_path / "sl.log.json").read_text())
    setup = training_setup("robot", "sl", "smoke")
    assert setup.dagger == DaggerStage(1, rounds=2)
    first = trained_model(setup.first_stage, study_cache)
    one = trained_model(setup.dagger_round([first.key]), study_cache)
    two = trained_model(setup.dagger_round([first.key, one.key]), study_cache)
    assert first.cache_hit and one.cache_hit and two.cache_hit  # studies.tools.train trained all three
    assert log["stages"] == [first.key, one.key, two.key] and log["model_key"] == two.key
    options = StudyOptions("closed_loop", "smoke", tmp_path, (0,), "serial", None, None, "cpu", study_cache, False)
    [model] = StudyRun(options).train([setup])  # a study trains (here: finds) the same chain
    assert model.key == two.key and model.cache_hit
    estimates = TrainingEstimator(study_cache).estimates(setup)
    assert [e.stage for e in estimates] == ["expert", "dagger", "dagger2"]
    episodes = setup.dataset.n_episodes
    assert estimates[2].train_samples == round(estimates[0].train_samples * (episodes + 2) / episodes)
