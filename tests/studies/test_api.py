"""The README's Python API example runs as written; a smoke study animates the episodes asked for."""

from __future__ import annotations

import re
from pathlib import Path

from studies import closed_loop

from .conftest import RERUN_WORLDS

ROOT = Path(__file__).resolve().parents[2]


def readme_api_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_api_example_runs(tmp_path, monkeypatch, study_cache):
    monkeypatch.chdir(tmp_path)  # its outputs land here
    # Its default cache (.dcil-cache) is the session's shared one: the same smoke models, trained once.
    (tmp_path / ".dcil-cache").symlink_to(study_cache, target_is_directory=True)
    namespace: dict = {}
    exec(compile(readme_api_example(), "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["plan"].status.is_success
    assert namespace["learned"].violations["dynamics"] <= 1e-5
    assert Path(namespace["episode"].animation).exists()
    assert namespace["results"]["study"] == "closed_loop"


def test_a_smoke_study_writes_one_animation_per_chosen_episode(tmp_path, study_cache):
    assert closed_loop.main(["--profile", "smoke", "--quiet", "--executor", "serial", "--animate", "2",
                             "--out", str(tmp_path), "--cache", str(study_cache), *RERUN_WORLDS]) == 0
    animations = sorted((tmp_path / "animations").glob("*.gif"))
    assert len(animations) == 2 and all(p.read_bytes()[:3] == b"GIF" for p in animations)
