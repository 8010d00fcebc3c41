"""The smoke runs of the four studies, shared by the study tests (one per session)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from studies import closed_loop, infeasible_start, loss_ablation, runtime

STUDIES = {"infeasible_start": infeasible_start, "loss_ablation": loss_ablation, "closed_loop": closed_loop,
           "runtime": runtime}
SMOKE_BUDGET_S = 60.0  # DESIGN §7 (measured here with a warm model cache after the first study)


@pytest.fixture(scope="session")
def smoke_runs(study_cache, tmp_path_factory) -> dict[str, tuple[Path, float]]:
    cache = study_cache
    runs = {}
    for name, module in STUDIES.items():
        out = tmp_path_factory.mktemp(name)
        started = time.perf_counter()
        code = module.main(["--profile", "smoke", "--out", str(out), "--cache", str(cache), "--quiet",
                            "--executor", "serial"])
        assert code == 0, name
        runs[name] = (out, time.perf_counter() - started)
    return runs


