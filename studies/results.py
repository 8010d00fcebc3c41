"""Study results: summaries (mean, std, 95 % CI), the results.json document and its schema.

``results.json`` holds, per world and method, each metric's summary over episodes and the raw
per-episode rows, plus the study, profile, seeds, software versions and git commit. Fields that
measure time on this machine live under keys named ``timing`` (and the creation date under
``created``); :func:`without_timing` drops them, which is what "the same seed gives the same
results" compares.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy import stats

SCHEMA_PATH = Path(__file__).with_name("results.schema.json")
SCHEMA_VERSION = 1
PACKAGES = ("casadi", "torch", "cvxpy", "osqp", "numpy", "scipy", "matplotlib", "gymnasium")


def summarise(values: Iterable[float | bool | None]) -> dict[str, float | int | None]:
    """Mean, sample std and the 95 % Student-t confidence interval of the finite values.

    NaN and None (e.g. "time to recover" of an episode that never recovered) are left out;
    ``n`` says how many values the summary rests on.
    """
    finite = np.array([float(v) for v in values if v is not None and math.isfinite(float(v))])
    n = int(finite.size)
    if n == 0:
        return {"mean": None, "std": None, "ci95_low": None, "ci95_high": None, "n": 0}
    mean = float(finite.mean())
    std = float(finite.std(ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * std / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half, "n": n}


def paired_difference(treatment: Sequence[float], control: Sequence[float]) -> dict[str, float | int | None]:
    """Summary of ``treatment - control`` over paired values (same seed and episode)."""
    if len(treatment) != len(control):
        raise ValueError("paired_difference needs the same number of values on both sides")
    return summarise([a - b for a, b in zip(treatment, control)
                      if a is not None and b is not None])


def summarise_rows(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> dict[str, dict]:
    """Each metric summarised over the per-episode rows (booleans count as 0/1, i.e. rates)."""
    return {name: summarise(row.get(name) for row in rows) for name in metrics}


def software_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def git_commit(folder: Path | None = None) -> str:
    """The checkout's commit (with ``+dirty`` when it has changes), or ``"unknown"``."""
    folder = folder or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def plain(value: Any) -> Any:
    """``value`` as JSON-ready data: arrays to lists, NumPy scalars to numbers, NaN/inf to None."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if hasattr(value, "value") and isinstance(getattr(value, "value"), str):  # enums
        return value.value
    return value


def without_timing(document: Any) -> Any:
    """``document`` with every ``timing`` and ``created`` field removed (for comparing runs)."""
    if isinstance(document, Mapping):
        return {k: without_timing(v) for k, v in document.items() if k not in ("timing", "created")}
    if isinstance(document, list):
        return [without_timing(v) for v in document]
    return document


def load_schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def validate(document: Mapping[str, Any]) -> None:
    """Raise ``jsonschema.ValidationError`` when ``document`` does not follow the schema."""
    import jsonschema

    jsonschema.validate(document, load_schema())
