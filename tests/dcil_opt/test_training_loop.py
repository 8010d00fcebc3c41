"""The training loop: learning-rate schedule, early stopping, the log's timing entries."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import dcil_opt.training as training
from dcil_opt import RobotWorld
from dcil_opt.training import TIMING_KEYS, TrainingConfig, TrainingData, train

from ..learned_fixtures import smoke_data


def small_smoke_data(n: int = 48) -> tuple[TrainingData, TrainingData]:
    """The first ``n`` training and validation samples of the robot's smoke data: these tests
    check the loop's schedule, stopping and log, which do not need the whole set (a third of the
    steps per epoch keeps each run to a few seconds)."""
    train_data, validation, _ = smoke_data("robot")
    first = lambda data: TrainingData(*(np.asarray(a[:n]) for a in (data.images, data.measurements,  # noqa: E731
                                                                    data.parameters, data.targets)))
    return first(train_data), first(validation)


def config(**changes) -> TrainingConfig:
    return TrainingConfig("il", **{"epochs": 3, "batch_size": 16, "progress": False, **changes})


def without_timing(log: list[dict[str, float]]) -> list[dict[str, float]]:
    """The log as comparisons of runs see it: no key that says "time" or "timing"."""
    return [{k: v for k, v in entry.items() if not timing(k)} for entry in log]


def timing(key: str) -> bool:
    return "time" in key or "timing" in key


def test_the_cosine_schedule_falls_per_step_and_the_constant_one_stays():
    train_data, validation = small_smoke_data()
    _, cosine = train(RobotWorld(), config(learning_rate=1e-3), train_data, validation)
    rates = [entry["learning_rate"] for entry in cosine]
    assert rates[0] == 1e-3 and rates[0] > rates[1] > rates[2] > 1e-5
    _, constant = train(RobotWorld(), config(learning_rate_schedule="constant"), train_data, validation)
    assert [entry["learning_rate"] for entry in constant] == [1e-3] * 3


def test_the_log_times_each_epoch_and_is_otherwise_the_same_for_a_seed():
    train_data, validation = small_smoke_data()
    logs = [train(RobotWorld(), config(epochs=2), train_data, validation)[1] for _ in range(2)]
    for entry in logs[0]:
        assert set(TIMING_KEYS) <= set(entry) and all(entry[key] > 0 for key in TIMING_KEYS)
        assert all(timing(key) for key in TIMING_KEYS)
    assert without_timing(logs[0]) == without_timing(logs[1])


def test_early_stopping_keeps_the_best_epoch(monkeypatch):
    """Validation losses 3, 2, 4, 5, 6, ...: with patience 2 training stops after epoch 4 and
    returns the weights of epoch 2."""
    train_data, validation = small_smoke_data()
    losses, states, original = iter([3.0, 2.0, 4.0, 5.0, 6.0, 7.0]), [], training.evaluate

    def scripted(policy, data, **kwargs):
        states.append({k: v.clone() for k, v in policy.state_dict().items()})
        return {**original(policy, data, **kwargs), "loss": next(losses)}

    monkeypatch.setattr(training, "evaluate", scripted)
    policy, log = train(RobotWorld(), config(epochs=6, early_stopping_patience=2), train_data, validation)
    assert [entry["val_loss"] for entry in log] == [3.0, 2.0, 4.0, 5.0]
    for name, value in policy.state_dict().items():
        assert torch.equal(value, states[1][name]), name
    assert any(not torch.equal(value, states[3][name]) for name, value in policy.state_dict().items())


@pytest.mark.parametrize("changes, field", [({"learning_rate_schedule": "step"}, "learning_rate_schedule"),
                                            ({"final_learning_rate_fraction": 2.0}, "final_learning_rate_fraction"),
                                            ({"early_stopping_patience": 0}, "early_stopping_patience")])
def test_bad_schedule_and_patience_are_refused_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=f"TrainingConfig.{field}"):
        TrainingConfig("il", **changes)
