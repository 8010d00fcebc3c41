"""The smoke runs of the four studies, shared by the study tests (one per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies import closed_loop, infeasible_start, loss_ablation, runtime
from studies.runner import ALL_WORLDS

STUDIES = {"infeasible_start": infeasible_start, "loss_ablation": loss_ablation, "closed_loop": closed_loop,
           "runtime": runtime}
# The smoke runs cover every registered world; a rerun compared with one names them too.
EVERY_WORLD = ["--worlds", *ALL_WORLDS]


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


