"""The model zoo: built in pieces, looked up after the cache, refused when tampered with, stale
after a revision bump, and one cache shared by two processes at once.

A smoke zoo of one world and method (seconds to train) stands in for the repository's ``models/``.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dcil_opt.checkpoints import checkpoint_provenance
from dcil_opt.methods import METHODS
from studies import closed_loop
from studies.framework.executors import Executor
from studies.framework.models import ModelSource, chain_stages, model_path, stored_model, trained_model
from studies.framework import models as models_module
from studies.framework.profiles import DaggerStage, training_setup
from studies.worlds.robot import RobotStudy
from studies.zoo.canaries import platform_record
from studies.zoo import Zoo, ZooIntegrityError, ZooSlot
from studies.zoo.__main__ import main as zoo_main
from studies.zoo.build import build
from studies.zoo.slots import SlotState, slot_key, slot_status, study_slots

ROOT = Path(__file__).resolve().parents[2]
SLOT = ZooSlot("robot", "il", "smoke", 0)
SETUP = training_setup("robot", "il", "smoke", 0)


@pytest.fixture(scope="module")
def smoke_zoo(tmp_path_factory) -> Path:
    """A zoo holding the smoke robot IL model, built by ``python -m studies.zoo build``."""
    folder = tmp_path_factory.mktemp("zoo")
    cache = tmp_path_factory.mktemp("build-cache")
    assert zoo_main(["build", "--profile", "smoke", "--seeds", "0", "--worlds", "robot", "--methods", "il",
                     "--zoo", str(folder), "--cache", str(cache), "--executor", "serial", "--quiet"]) == 0
    return folder


def test_build_publishes_the_model_with_its_manifest_entry(smoke_zoo):
    [entry] = Zoo(smoke_zoo).entries().values()
    assert entry.slot == SLOT and entry.key == slot_key(SLOT) == chain_stages(SETUP)[-1][1]
    path = Zoo(smoke_zoo).verified_path(entry)
    assert path == smoke_zoo / "robot" / "smoke" / f"il-seed0-{entry.key}.pt" and entry.bytes == path.stat().st_size
    assert entry.training["method"] == "il" and entry.training["seed"] == 0 and "progress" not in entry.training
    assert entry.train_samples > 0 and entry.validation_samples > 0 and entry.epochs_run >= 1
    assert 1 <= entry.best_epoch <= entry.epochs_run and entry.best_val_loss > 0
    assert entry.training_wall_s > 0 and entry.training_cpu_s > 0 and entry.chain_wall_s >= entry.training_wall_s
    assert entry.commit and entry.dataset_key == SETUP.dataset.key()
    assert len(entry.weights_sha256) == 64 and entry.stages == (entry.key,)
    assert entry.platform == platform_record()  # the whole chain was trained here
    assert [s.state for s in slot_status(Zoo(smoke_zoo), [SLOT])] == [SlotState.PRESENT]


def test_a_study_takes_the_zoo_model_with_an_empty_cache_and_records_it(smoke_zoo, tmp_path, capsys):
    out, cache = tmp_path / "out", tmp_path / "cache"
    code = closed_loop.main(["--profile", "smoke", "--worlds", "robot", "--methods", "il", "--executor", "serial",
                             "--quiet", "--out", str(out), "--cache", str(cache), "--zoo", str(smoke_zoo)])
    assert code == 0
    record = json.loads((out / "results.json").read_text())["config"]["models"]["robot/seed0/il"]
    entry = Zoo(smoke_zoo).entry(record["key"])
    assert record["source"] == "zoo" and record["sha256"] == entry.sha256
    assert Path(record["path"]) == smoke_zoo / entry.file
    assert "model robot/seed0/il: zoo" in capsys.readouterr().out
    assert not (cache / "models").exists()  # nothing trained, no data set built
    assert not any(cache.glob("dataset-*"))


def test_the_cache_comes_before_the_zoo_and_retrain_ignores_the_zoo(smoke_zoo, tmp_path):
    zoo_model = stored_model(SETUP, tmp_path, smoke_zoo)
    assert zoo_model.source is ModelSource.ZOO
    assert stored_model(SETUP, tmp_path, None) is None  # --retrain: the zoo is not looked in
    trained = trained_model(SETUP, tmp_path, zoo=None)
    assert trained.source is ModelSource.TRAINED and trained.path == model_path(tmp_path, "il", zoo_model.key)
    # Training is deterministic: the cache's weights are bit for bit the zoo's (the files differ in
    # the wall times their logs hold).
    assert checkpoint_provenance(trained.path)[2] == Zoo(smoke_zoo).entry(trained.key).weights_sha256
    again = trained_model(SETUP, tmp_path, zoo=smoke_zoo)
    assert again.source is ModelSource.CACHE and again.path == trained.path


def test_a_tampered_zoo_file_is_refused_and_never_loaded(smoke_zoo, tmp_path, monkeypatch, capsys):
    zoo = tmp_path / "zoo"
    (zoo / "robot").mkdir(parents=True)
    (zoo / "manifest.json").write_text((smoke_zoo / "manifest.json").read_text())
    [entry] = Zoo(zoo).entries().values()
    (zoo / "robot" / "smoke").mkdir()
    data = bytearray((smoke_zoo / entry.file).read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit of one weight
    (zoo / entry.file).write_bytes(bytes(data))
    loaded = []
    monkeypatch.setattr("studies.framework.models.load_checkpoint", lambda *a, **k: loaded.append(a))
    with pytest.raises(ZooIntegrityError, match="refusing to load it"):
        stored_model(SETUP, tmp_path / "cache", zoo)
    assert loaded == []
    code = closed_loop.main(["--profile", "smoke", "--worlds", "robot", "--methods", "il", "--executor", "serial",
                             "--quiet", "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
                             "--zoo", str(zoo)])
    error = capsys.readouterr().err
    assert code == 2 and error.count("\n") == 1 and "SHA-256" in error and entry.file.split("/")[-1] in error
    assert [s.state for s in slot_status(Zoo(zoo), [SLOT])] == [SlotState.DAMAGED]
    (zoo / entry.file).unlink()
    with pytest.raises(ZooIntegrityError, match="is missing"):
        stored_model(SETUP, tmp_path / "cache", zoo)


def test_a_revision_bump_marks_the_methods_zoo_models_stale(smoke_zoo, monkeypatch):
    before = slot_key(SLOT)
    monkeypatch.setitem(METHODS, "il", dataclasses.replace(METHODS["il"], training_revision=METHODS["il"].training_revision + 1))
    [status] = slot_status(Zoo(smoke_zoo), [SLOT])
    assert status.state is SlotState.STALE and status.key != before and status.entry.key == before
    assert stored_model(SETUP, smoke_zoo / "no-cache", smoke_zoo) is None  # the old key is not what the code trains
    # Another method's entry is untouched by IL's bump.
    assert slot_status(Zoo(smoke_zoo), [ZooSlot("robot", "sl", "smoke", 0)])[0].state is SlotState.MISSING


def test_status_lists_the_default_studies_models(smoke_zoo, capsys):
    assert len(study_slots()) == 2 * 4 * 3  # two worlds, four learned methods, seeds 0-2
    assert len(study_slots(norms=("unsquared", "squared"))) == 2 * 4 * 3 + 2 * 2 * 3  # + squared SL and DCIL
    assert zoo_main(["status", "--profile", "smoke", "--seeds", "0", "--worlds", "robot", "--zoo", str(smoke_zoo)]) == 0
    lines = capsys.readouterr().out.splitlines()
    states = {line.split()[0]: line.split()[1] for line in lines[1:5]}
    assert states == {"robot/il/smoke/seed0": "present", "robot/sl/smoke/seed0": "missing",
                      "robot/dkm/smoke/seed0": "missing", "robot/dcil/smoke/seed0": "missing"}
    assert lines[5].startswith("1 present, 3 missing, 0 stale, 0 damaged of 4")
    assert lines[6].startswith("left: 3 model(s)")


def test_the_budget_stops_the_build_between_models(tmp_path):
    with Executor("serial", progress=False) as executor:
        [outcome] = build([ZooSlot("robot", "sl", "smoke", 0)], tmp_path / "cache", tmp_path / "zoo", executor,
                          budget_min=1e-9)
    assert not outcome.published and outcome.stages_done == 0 and Zoo(tmp_path / "zoo").entries() == {}


def test_a_dagger_stage_is_built_beside_the_model_the_studies_use(smoke_zoo, tmp_path, monkeypatch):
    """``--dagger-episodes``: the first stage comes from the zoo (not trained again) and drives the
    round; the round's model is published beside it, under the key the profile would give it, and
    a second such build replaces neither; a plain publish of the chain keeps its first stage."""
    zoo = tmp_path / "zoo"
    shutil.copytree(smoke_zoo, zoo)
    [first] = Zoo(zoo).entries().values()
    one, two = DaggerStage(1), DaggerStage(2)
    assert slot_status(Zoo(zoo), [SLOT], one)[0].state is SlotState.MISSING  # not stale: the chain starts from it
    trained = []
    real_train = models_module._train_into_cache
    monkeypatch.setattr(models_module, "_train_into_cache",
                        lambda setup, *args: trained.append(setup) or real_train(setup, *args))
    arguments = ["build", "--profile", "smoke", "--seeds", "0", "--worlds", "robot", "--methods", "il", "--zoo", str(zoo),
                 "--cache", str(tmp_path / "cache"), "--executor", "serial", "--quiet", "--dagger-episodes"]
    assert zoo_main([*arguments, "1"]) == 0
    assert [setup.dataset.on_policy.model_key for setup in trained] == [first.key]  # the round alone
    [status] = slot_status(Zoo(zoo), [SLOT], one)
    round_entry = status.entry
    assert status.state is SlotState.PRESENT and round_entry.stages == (first.key, status.key)
    # The first stage's measured chain, then this build's roll-outs and training.
    assert round_entry.chain_wall_s >= first.chain_wall_s + round_entry.training_wall_s
    assert Zoo(zoo).verified_path(first).exists() and slot_status(Zoo(zoo), [SLOT])[0].key == first.key
    assert zoo_main([*arguments, "2"]) == 0
    second = slot_status(Zoo(zoo), [SLOT], two)[0].entry
    assert set(Zoo(zoo).entries()) == {first.key, round_entry.key, second.key}
    Zoo(zoo).publish(Zoo(zoo).verified_path(round_entry), round_entry)  # a plain build's publish
    assert set(Zoo(zoo).entries()) == {first.key, round_entry.key}
    assert not (zoo / second.file).exists()
    sizes = dict(RobotStudy.sizes)  # the key the profile gives the chain once it has that stage
    sizes["smoke"] = dataclasses.replace(sizes["smoke"], dagger_episodes=1)
    monkeypatch.setattr(RobotStudy, "sizes", sizes)
    assert slot_key(SLOT) == status.key


def test_a_damaged_model_is_rebuilt_and_a_damaged_first_stage_retrained(smoke_zoo, tmp_path):
    """``zoo build`` repairs a slot whose file was altered (it trains its model again instead of
    refusing it), and a chain whose first stage's zoo file was altered trains that stage again."""
    zoo = tmp_path / "zoo"
    shutil.copytree(smoke_zoo, zoo)
    [first] = Zoo(zoo).entries().values()
    with open(zoo / first.file, "ab") as handle:
        handle.write(b"tampered")
    arguments = ["build", "--profile", "smoke", "--seeds", "0", "--worlds", "robot", "--methods", "il", "--zoo", str(zoo),
                 "--executor", "serial", "--quiet"]
    assert zoo_main([*arguments, "--cache", str(tmp_path / "cache-a"), "--dagger-episodes", "1"]) == 0
    [round_status] = slot_status(Zoo(zoo), [SLOT], DaggerStage(1))
    assert round_status.state is SlotState.PRESENT and round_status.entry.stages[0] == first.key
    assert model_path(tmp_path / "cache-a", "il", first.key).exists()  # trained again, not loaded
    assert round_status.entry.chain_wall_s >= round_status.entry.training_wall_s  # the whole chain, here
    assert slot_status(Zoo(zoo), [SLOT])[0].state is SlotState.DAMAGED
    assert zoo_main([*arguments, "--cache", str(tmp_path / "cache-b")]) == 0
    [repaired] = slot_status(Zoo(zoo), [SLOT])
    assert repaired.state is SlotState.PRESENT and repaired.entry.weights_sha256 == first.weights_sha256


def test_bad_flags_exit_2_with_one_line(capsys):
    assert zoo_main(["build", "--budget-min", "0"]) == 2
    assert zoo_main(["status", "--methods", "expert"]) == 2
    assert zoo_main(["status", "--dagger-episodes", "0"]) == 2
    assert zoo_main(["build", "--dagger-episodes", "5", "--dagger-rounds", "0"]) == 2
    assert zoo_main(["status", "--dagger-rounds", "2"]) == 2
    assert zoo_main(["nonsense"]) == 2
    assert all(line.startswith("error: ") for line in capsys.readouterr().err.splitlines())


CONCURRENT = """
import sys, time
from sims.datasets import build_dataset
from studies.framework.models import trained_model
from studies.framework.profiles import training_setup
setup = training_setup("robot", "dkm", "smoke", 0)
start = float(sys.argv[2])
while time.time() < start:
    time.sleep(0.01)
hit = build_dataset(setup.dataset, sys.argv[1]).cache_hit
model = trained_model(setup, sys.argv[1], zoo=None)
print(hit, model.source.value, model.sha256)
"""


def test_two_processes_on_one_cache_build_the_data_and_train_the_model_once(tmp_path):
    start = str(time.time() + 4)  # both processes have imported everything before either starts
    processes = [subprocess.Popen([sys.executable, "-c", CONCURRENT, str(tmp_path), start], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [process.communicate(timeout=300) for process in processes]
    assert all(process.returncode == 0 for process in processes), [err for _, err in outputs]
    rows = sorted(out.split() for out, _ in outputs)
    # The second waited for the first's lock, then loaded what the first had stored.
    assert [row[0] for row in rows] == ["False", "True"]
    assert sorted(row[1] for row in rows) == ["cache", "trained"]
    assert rows[0][2] == rows[1][2]
    assert len(list(tmp_path.glob("dataset-*.npz"))) == 1 and len(list((tmp_path / "models").glob("*.pt"))) == 1
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.slow
def test_two_studies_at_once_on_one_cache_train_their_shared_model_once(tmp_path):
    """infeasible_start and closed_loop started together on one empty cache: both need robot DCIL;
    one trains it, the other takes the trained file from the cache (after waiting for the first's
    lock, or after it finished: which, the processes' timing decides; the lock itself is pinned by
    the test above, with both processes released at one instant), and both plan with that file."""
    cache = tmp_path / "cache"
    commands = [[sys.executable, "-m", f"studies.{study}", "--profile", "smoke", "--worlds", "robot", "--methods",
                 "dcil", "--cache", str(cache), "--retrain", "--executor", "serial", "--out", str(tmp_path / study)]
                for study in ("infeasible_start", "closed_loop")]
    processes = [subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for command in commands]
    outputs = [process.communicate(timeout=600) for process in processes]
    assert all(process.returncode == 0 for process in processes), [err[-2000:] for _, err in outputs]
    found = [re.search(r"^model robot/seed0/dcil: (\S+) (.+) \(sha256 ", out, re.MULTILINE) for out, _ in outputs]
    assert all(found), [out[-2000:] for out, _ in outputs]
    assert sorted(match.group(1) for match in found) == ["cache", "trained"]
    assert len({match.group(2) for match in found}) == 1  # the same file
    assert len(list((cache / "models").glob("*.pt"))) == 1 and not list(cache.rglob("*.tmp"))
    digests = {json.loads((tmp_path / study / "results.json").read_text())["config"]["models"]["robot/seed0/dcil"]["sha256"]
               for study in ("infeasible_start", "closed_loop")}
    assert len(digests) == 1


def test_path_prints_the_verified_file_a_method_plans_with(smoke_zoo, capsys):
    assert zoo_main(["path", "robot", "il", "--profile", "smoke", "--zoo", str(smoke_zoo)]) == 0
    printed = Path(capsys.readouterr().out.strip())
    assert printed == Zoo(smoke_zoo).verified_path(Zoo(smoke_zoo).entry(slot_key(SLOT)))
    # DKM<= plans with DKM's model, which this zoo lacks: one line naming the build that makes it.
    assert zoo_main(["path", "robot", "dkm-corr", "--profile", "smoke", "--zoo", str(smoke_zoo)]) == 2
    assert "robot/dkm/smoke/seed0" in capsys.readouterr().err
    assert zoo_main(["path", "robot", "ipopt", "--zoo", str(smoke_zoo)]) == 2  # plans without a model


def test_a_manifest_entry_naming_a_file_outside_its_slot_is_refused(smoke_zoo, tmp_path):
    zoo = tmp_path / "zoo"
    shutil.copytree(smoke_zoo, zoo)
    document = json.loads((zoo / "manifest.json").read_text())
    [record] = document["models"].values()
    record["file"] = "../../outside.pt"  # would make publish() replace, and a lookup read, a file elsewhere
    (zoo / "manifest.json").write_text(json.dumps(document))
    with pytest.raises(ZooIntegrityError, match="names the file"):
        Zoo(zoo).entries()
    (zoo / "manifest.json").write_text(json.dumps({"format": 1, "models": {"k": {"key": "k"}}}))
    with pytest.raises(ZooIntegrityError, match="malformed"):
        Zoo(zoo).entries()
