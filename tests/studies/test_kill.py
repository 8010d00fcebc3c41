"""A study killed (SIGKILL) while it builds a data set or trains a model resumes on rerun and ends
with the results of an uninterrupted run (the robot world's part of results.json, without its timing
fields: the killed work is the robot's).

Each test starts from a copy of the session's smoke cache with one entry removed (the robot data
set, or the first model the study trains), so the killed run reaches that work within seconds; it
is killed once its progress bar shows the work under way. What it left in the cache must be whole
or absent (no partial file under a final name); the rerun, in this process, rebuilds only what is
missing and must reproduce the uninterrupted smoke run of tests/studies/conftest.py.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from dcil_opt.methods import TRAINED_METHODS
from dcil_opt.training import load_checkpoint
from sims.datasets import build_dataset
from studies import infeasible_start
from studies.framework.models import _stored_images, model_key, model_path
from studies.framework.profiles import training_setup
from .conftest import RERUN_WORLDS, world_part

ROOT = Path(__file__).resolve().parents[2]
# Progress bars on: they say when to kill. The robot world's work is killed and compared.
ARGUMENTS = ["--profile", "smoke", "--executor", "serial", *RERUN_WORLDS]
WAIT_LIMIT_S = 300  # a run that never shows the progress looked for fails the test instead of hanging


def run_until(out: Path, cache: Path, pattern: bytes) -> int:
    """Start the study in a subprocess and SIGKILL it once its stderr matches ``pattern``; returns
    its exit status (-9 when killed)."""
    process = subprocess.Popen([sys.executable, "-m", "studies.infeasible_start", *ARGUMENTS, "--out", str(out),
                                "--cache", str(cache)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen, started = b"", time.monotonic()
    try:
        while time.monotonic() - started < WAIT_LIMIT_S:
            ready, _, _ = select.select([process.stderr], [], [], 1.0)
            chunk = os.read(process.stderr.fileno(), 65536) if ready else b""
            if ready and not chunk:
                break  # the study ended before the work was seen
            seen = (seen + chunk)[-4096:]
            if re.search(pattern, seen):
                process.send_signal(signal.SIGKILL)
                break
    finally:
        if process.poll() is None and not re.search(pattern, seen):
            process.kill()
        process.wait()
        process.stderr.close()
    assert re.search(pattern, seen), seen[-500:]
    return process.returncode


def assert_cache_whole(cache: Path) -> None:
    """Every entry under a final name is complete: data sets match their hash, image files their
    digest, checkpoints load (temporary files of the killed writes may remain; they are never read)."""
    def sha256(path: Path) -> str:
        return hashlib.sha256(path.read_bytes()).hexdigest()

    for meta in cache.glob("dataset-*.json"):
        entry = json.loads(meta.read_text())
        assert sha256(cache / f"dataset-{entry['key']}.npz") == entry["sha256"]
    for images in (cache / "images").glob("*.npy"):
        digest = images.with_name(images.name + ".sha256")
        assert not digest.exists() or digest.read_text().strip() == sha256(images)
    for model in (cache / "models").glob("*.pt"):
        load_checkpoint(model)


def smoke_copy(study_cache: Path, tmp_path: Path) -> Path:
    cache = tmp_path / "cache"
    shutil.copytree(study_cache, cache, ignore=shutil.ignore_patterns("*.tmp"))
    return cache


def results(out: Path, cache: Path) -> dict:
    """The robot part of results.json of ``out`` without timing fields, the cache folder's name
    replaced (the model paths in its config name it)."""
    text = (out / "results.json").read_text().replace(str(cache), "CACHE")
    return world_part(json.loads(text))


def rerun_matches(reference: Path, reference_cache: Path, out: Path, cache: Path) -> None:
    assert not (out / "results.json").exists()  # the killed run wrote no results
    assert infeasible_start.main([*ARGUMENTS, "--quiet", "--out", str(out), "--cache", str(cache)]) == 0
    assert results(out, cache) == results(reference, reference_cache)


def test_killed_while_building_a_data_set(smoke_runs, study_cache, tmp_path):
    cache = smoke_copy(study_cache, tmp_path)
    setup = training_setup("robot", TRAINED_METHODS[0], "smoke")
    key = setup.dataset.key()
    for suffix in ("npz", "json"):
        (cache / f"dataset-{key}.{suffix}").unlink()
    # A study whose models are all stored builds no data: one of them is removed, so it must.
    model_path(cache, setup.training.method, model_key(key, setup.training)).unlink()
    out = tmp_path / "out"
    assert run_until(out, cache, rb"robot expert episodes[^\r\n]*?\| *[1-9]\d*/\d+") == -signal.SIGKILL
    assert not (cache / f"dataset-{key}.npz").exists()  # killed mid-build: no data set under its name
    assert_cache_whole(cache)
    rerun_matches(smoke_runs["infeasible_start"], study_cache, out, cache)
    assert build_dataset(training_setup("robot", TRAINED_METHODS[0], "smoke").dataset, cache).cache_hit


def test_killed_while_training(smoke_runs, study_cache, tmp_path):
    cache = smoke_copy(study_cache, tmp_path)
    setup = training_setup("robot", TRAINED_METHODS[0], "smoke")  # the study's first training job
    path = model_path(cache, setup.training.method, model_key(setup.dataset.key(), setup.training))
    path.unlink()
    others = {p: p.stat().st_mtime_ns for p in (cache / "models").glob("*.pt")}
    out = tmp_path / "out"
    assert run_until(out, cache, rb"training:") == -signal.SIGKILL
    assert not path.exists()  # killed mid-training: no checkpoint under its name
    assert_cache_whole(cache)
    rerun_matches(smoke_runs["infeasible_start"], study_cache, out, cache)
    assert path.exists() and all(p.stat().st_mtime_ns == t for p, t in others.items())  # only it was trained
    split = build_dataset(setup.dataset, cache).train
    assert _stored_images(cache / "images" / f"{split.key}-train-images2.npy", split) is not None
