"""A profile's DAgger stage: the studies, studies.train and the dry run train it after the first
model, on the first model's own on-policy episodes."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sims.datasets import build_dataset
from studies.estimate import TrainingEstimator
from studies.models import trained_model
from studies.profiles import DaggerStage, training_setup
from studies.runner import StudyRun, StudyOptions
from studies.train import main as train_main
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
    stage = setup.dagger_stage("abc123")
    assert stage.dagger is None and stage.training == setup.training
    on_policy = stage.dataset.on_policy
    assert (on_policy.method, on_policy.model_key, on_policy.n_episodes, on_policy.expert_share) == ("sl", "abc123", 2, 0.25)
    shared = setup.dagger_stage("def456", driver="il").dataset.on_policy  # another method's model drives
    assert (shared.method, shared.model_key) == ("il", "def456")
    with pytest.raises(ValueError, match="no DAgger stage"):
        setup.first_stage.dagger_stage("abc123")
    assert setup.dagger_stage("abc123").dataset.on_policy.drop_repeats is False
    dropping = dataclasses.replace(setup, dagger=DaggerStage(2, drop_repeats=True)).dagger_stage("abc123")
    assert dropping.dataset.on_policy.drop_repeats is True
    for bad in ({"episodes": 0}, {"episodes": 1, "expert_share": 1.0}, {"episodes": 1, "drop_repeats": "yes"}):
        with pytest.raises(ValueError, match="DaggerStage"):
            DaggerStage(**bad)


def test_a_study_trains_the_dagger_stage_after_the_first(smoke_with_dagger, study_cache, tmp_path):
    options = StudyOptions("closed_loop", "smoke", tmp_path, (0,), "serial", None, None, "cpu", study_cache, False)
    setup = training_setup("robot", "sl", "smoke")
    assert setup.dagger == DaggerStage(1)
    [model] = StudyRun(options).train([setup])
    first = trained_model(setup.first_stage, study_cache)  # a cache hit: the study trained it
    assert first.cache_hit and model.key != first.key
    stage = setup.dagger_stage(first.key)
    stage_model = trained_model(stage, study_cache)
    assert stage_model.cache_hit and stage_model.key == model.key  # the study trained it, not this line
    splits = build_dataset(stage.dataset, study_cache)  # the study built it
    expert = build_dataset(setup.dataset, study_cache)
    assert len(splits.train) + len(splits.validation) > len(expert.train) + len(expert.validation)


def test_studies_train_trains_both_stages(smoke_with_dagger, study_cache, tmp_path, capsys):
    assert train_main(["--world", "robot", "--method", "sl", "--profile", "smoke", "--out", str(tmp_path),
                       "--cache", str(study_cache), "--quiet"]) == 0
    assert "after its DAgger stage" in capsys.readouterr().out
    log = json.loads((tmp_path / "sl.log.json").read_text())
    setup = training_setup("robot", "sl", "smoke")
    first = trained_model(setup.first_stage, study_cache)
    assert log["stages"] == [first.key, log["model_key"]]
    second = trained_model(setup.dagger_stage(first.key), study_cache)
    assert second.cache_hit and log["model_key"] == second.key


def test_the_dry_run_estimates_the_dagger_stage_from_the_episodes_it_adds(smoke_with_dagger, study_cache):
    setup = training_setup("robot", "sl", "smoke")
    expert, dagger = TrainingEstimator(study_cache).estimates(setup)
    assert (expert.stage, dagger.stage) == ("expert", "dagger")
    episodes = setup.dataset.n_episodes
    assert dagger.train_samples == round(expert.train_samples * (episodes + 1) / episodes)
    assert dagger.epoch_s / dagger.train_samples == pytest.approx(expert.epoch_s / expert.train_samples)
