"""The smoke runs of the five studies, shared by the study tests (one per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from typing import Any

from studies import budget, closed_loop, infeasible_start, loss_ablation, runtime
from studies.framework.results import without_timing
from studies.framework.runner import ALL_WORLDS

STUDIES = {"infeasible_start": infeasible_start, "loss_ablation": loss_ablation, "closed_loop": closed_loop,
           "runtime": runtime, "budget": budget}
# The smoke runs cover every registered world.
EVERY_WORLD = ["--worlds", *ALL_WORLDS]
# A rerun that checks a study's machinery (a kill, a resume, an executor) runs one world and is
# compared with that world's part of the shared smoke run: every world goes through the same
# machinery, and running them all again would only cost time.
RERUN_WORLD = "robot"
RERUN_WORLDS = ["--worlds", RERUN_WORLD]


def world_part(document: dict[str, Any], world: str = RERUN_WORLD) -> dict[str, Any]:
    """A results.json document without its timing fields, its commit and its models' sources and
    file digests, narrowed to ``world``: its section, and its scenarios, models, training and tracker
    entries in the config. (These are provenance, not results: the shared smoke run and a later run
    of the same session differ in the commit when a commit is made while the suite runs; a model the
    first run trained, the second finds in the cache or trains again, and a file trained again
    differs in its log's wall times. Its weights' digest stays.)"""
    document = {key: value for key, value in without_timing(document).items() if key != "git_commit"}
    config = dict(document["config"])
    config["scenarios"] = [s for s in config["scenarios"] if s["world"] == world]
    for name in ("models", "training", "trackers"):
        config[name] = {key: value for key, value in config[name].items() if key.split("/")[0] == world}
    config["models"] = {key: {field: value for field, value in model.items() if field not in ("source", "sha256")}
                        for key, model in config["models"].items()}
    return {**document, "config": config, "worlds": {world: document["worlds"][world]}}


@pytest.fixture(scope="session")
def smoke_runs(study_cache, tmp_path_factory) -> dict[str, Path]:
    """Output folder of each study's smoke run (serial executor, one shared cache), over every
    registered world (runtime: its own two)."""
    cache = study_cache
    runs = {}
    for name, module in STUDIES.items():
        out = tmp_path_factory.mktemp(name)
        worlds = [] if module is runtime else EVERY_WORLD
        code = module.main(["--profile", "smoke", "--out", str(out), "--cache", str(cache), "--quiet",
                            "--executor", "serial", *worlds])
        assert code == 0, name
        runs[name] = out
    return runs


