"""``--dry-run``: every model a study would train is estimated; none is trained, no episode runs."""

from __future__ import annotations

import re

import pytest

from dcil_opt.methods import TRAINED_METHODS
from dcil_opt.training import load_checkpoint
from sims.datasets import build_dataset
from studies import infeasible_start, loss_ablation
from studies.framework import estimate, runner
from studies.framework.profiles import training_setup

ROW = re.compile(r"^(robot|driving)\s+(il|sl|dkm|dcil)\s+expert\s+(\d+)\s+(unsquared|squared)\s+[\d,]+\s+\d+\s+"
                 r"[\d.]+\s+[\d.]+$")  # smoke: no DAgger stage


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A cache of this module's own: no other test's models in it."""
    return tmp_path_factory.mktemp("dry-run-cache")


@pytest.fixture
def guarded(monkeypatch) -> list[int]:
    """Counts the setups each StudyRun.train call gets; training, data preparation and episodes fail."""
    counts: list[int] = []
    original = runner.StudyRun.train

    def train(self, setups):
        counts.append(len(setups))
        return original(self, setups)

    def forbidden(*args, **kwargs):
        raise AssertionError("a dry run trained, prepared data or ran an episode")

    monkeypatch.setattr(runner.StudyRun, "train", train)
    for name in ("train_job", "prepare_training_data", "run_persisted"):
        monkeypatch.setattr(runner, name, forbidden)
    # One batch pair per measured rate keeps the smoke measurements to a few seconds on 2 cores.
    monkeypatch.setattr(estimate, "RATE_SAMPLES", 32)
    return counts


def _dry_run(module, cache, out, capsys) -> list[tuple[str, ...]]:
    assert module.main(["--profile", "smoke", "--dry-run", "--quiet", "--executor", "serial",
                        "--cache", str(cache), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("study total: ") and " min " in line for line in lines)
    assert any("measured on cpu" in line for line in lines)
    assert not (cache / "models").exists() and not list(cache.rglob("*.pt")), "a model was trained"
    assert not out.exists(), "an episode ran or an output was written"
    return [match.groups() for match in map(ROW.match, lines) if match]


def test_infeasible_start_dry_run_estimates_every_model(cache, tmp_path, guarded, capsys):
    rows = _dry_run(infeasible_start, cache, tmp_path / "out", capsys)
    assert len(rows) == sum(guarded) == 2 * len(TRAINED_METHODS)  # both worlds, seed 0
    assert {(world, method) for world, method, _, _ in rows} == {
        (world, method) for world in ("robot", "driving") for method in TRAINED_METHODS}


def test_loss_ablation_dry_run_reports_the_models_of_both_norms(cache, tmp_path, guarded, capsys):
    rows = _dry_run(loss_ablation, cache, tmp_path / "out", capsys)
    assert len(guarded) == 2, "one train() call per norm"
    assert len(rows) == sum(guarded) == 2 * len(loss_ablation.METHODS) * len(loss_ablation.NORMS)
    assert {(world, method, norm) for world, method, _, norm in rows} == {
        (world, method, norm) for world in ("robot", "driving") for method in loss_ablation.METHODS
        for norm in loss_ablation.NORMS}


def test_a_dry_run_placeholder_model_cannot_be_loaded():
    with pytest.raises(ValueError, match="cannot read checkpoint"):
        load_checkpoint(estimate.placeholder_model(training_setup("robot", "dcil", "smoke")).path)


@pytest.mark.parametrize("world", ["robot", "driving"])
def test_the_samples_estimate_is_near_the_built_training_split(world, cache):
    # Within 2x: the smoke training split holds 1 (driving) to 4 (robot, one of them a failed
    # episode without samples) episodes whose lengths vary 1.7-1.8x (robot 37-68 samples, driving
    # 45-77), against the mean of the first two; the estimate is 1.75x (robot) and 1.53x (driving)
    # the built split. With the default profile's 32 and 10 training episodes it is within 7 % and
    # 14 % of the built split (measured, too slow for this test).
    spec = training_setup(world, "dcil", "smoke").dataset
    built = len(build_dataset(spec, cache).train)
    assert built / 2 <= estimate.estimated_train_samples(spec) <= 2 * built
