"""Study results: summaries (mean, std, 95 % interval), the results.json document and its schema.

``results.json`` holds, per world and method, each metric's summary over episodes and the raw
per-episode rows, plus the study, profile, seeds, software versions and git commit. Fields that
measure time on this machine live under keys named ``timing`` (and the creation date under
``created``); :func:`without_timing` drops them, which is what "the same seed gives the same
results" compares.

Intervals: a rate (values that are all booleans) gets the Wilson score interval, a continuous
metric the Student-t one (``"student-t-in-range"``: intersected with the range the metric's values
can take, e.g. [0, 100] for a driving score; the true mean lies inside that range, so the
intersection keeps the interval's coverage and only drops impossible values), a paired difference of rates Newcombe's hybrid score interval (1998,
method 10) and a paired difference of continuous values the t interval on the differences; a
paired relative change (:func:`paired_relative_change`) the delta method's interval for a ratio of
means. Each
summary names its method under ``interval``; with fewer than 2 samples it is ``"undefined"`` and
the bounds are None (one sample says nothing about the spread).

Those intervals treat every episode as an independent draw. Over several training seeds they are
not: one model's episodes fail together, so most of the spread is between seeds and the episode
intervals come out too narrow. :func:`summarise_seeds` takes the seed as the unit instead: each
seed's mean over its episodes, then the Student-t interval over those means (``"student-t-over-
seeds"``, intersected with the metric's range; a rate's range is [0, 1]), undefined below 2 seeds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Literal, Mapping, Sequence

import numpy as np
from scipy import stats

from dcil_opt import WORLDS

SCHEMA_PATH = Path(__file__).with_name("results.schema.json")
# 3: the student-t-in-range interval; 4: the between-seed summaries (seed_metrics); 5: the report's record
SCHEMA_VERSION = 5
PACKAGES = ("casadi", "torch", "cvxpy", "osqp", "numpy", "scipy", "matplotlib", "gymnasium")
Kind = Literal["auto", "rate", "continuous"]
Summary = dict[str, float | int | str | None]
ValueRange = tuple[float, float]  # (lowest, highest) value a metric can take; +-inf for no bound
Z95 = float(stats.norm.ppf(0.975))
MIN_SAMPLES = 2  # below this every interval is reported as undefined


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of the proportion ``successes / n`` (``n >= 1``); always
    inside [0, 1], and never of zero width."""
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval needs 0 <= successes <= n and n >= 1, got {successes} of {n}")
    p, z2 = successes / n, Z95 ** 2
    centre = (successes + z2 / 2) / (n + z2)
    half = Z95 / (n + z2) * math.sqrt(successes * (1 - p) + z2 / 4)
    # At 0 and n the bound is 0 (or 1) exactly; the rounding of centre - half would move it by an ulp.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def newcombe_paired_interval(both: int, only_treatment: int, only_control: int,
                             neither: int) -> tuple[float, float]:
    """95 % interval of p_treatment - p_control from paired booleans: Newcombe's hybrid score
    interval (Stat. Med. 17:2635, 1998, method 10).

    The counts are the paired 2x2 table: both true, only the treatment's, only the control's,
    neither. The Wilson intervals of the two marginals are combined with the correlation phi of
    the pairs, which Newcombe corrects for continuity (towards 0 by n/2 when positive) so that
    the interval does not come out too narrow.
    """
    counts = (both, only_treatment, only_control, neither)
    if min(counts) < 0 or sum(counts) < 1:
        raise ValueError(f"newcombe_paired_interval needs counts >= 0 and at least one pair, got {counts}")
    n = sum(counts)
    treatment, control = both + only_treatment, both + only_control
    p1, p2 = treatment / n, control / n
    l1, u1 = wilson_interval(treatment, n)
    l2, u2 = wilson_interval(control, n)
    margins = treatment * (n - treatment) * control * (n - control)
    cross = both * neither - only_treatment * only_control
    if margins == 0 or 0 <= cross <= n / 2:
        phi = 0.0  # a constant marginal has no correlation; a small positive one is corrected to 0
    else:
        phi = (cross - n / 2 if cross > 0 else cross) / math.sqrt(margins)
    difference = p1 - p2
    # x^2 - 2 phi x y + y^2 >= (x - y)^2 >= 0 for |phi| <= 1; max() only absorbs rounding.
    below = math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    above = math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return max(-1.0, difference - below), min(1.0, difference + above)


def _is_boolean(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _present(value: Any) -> bool:
    """Not None and not NaN (e.g. "time to recover" of an episode that never recovered)."""
    return value is not None and (_is_boolean(value) or math.isfinite(float(value)))


def _resolve(values: Sequence[Any], kind: Kind) -> Literal["rate", "continuous"]:
    """``kind`` decided from the values when "auto": all booleans make a rate. A mix of booleans
    and numbers is refused, since it usually means a row stored a rate as 0/1 in some episodes."""
    booleans = sum(_is_boolean(v) for v in values)
    if kind == "auto":
        if 0 < booleans < len(values):
            raise ValueError("summarise: the values mix booleans and numbers; pass kind='rate' or 'continuous'")
        return "rate" if values and booleans == len(values) else "continuous"
    if kind == "rate" and any(float(v) not in (0.0, 1.0) for v in values):
        raise ValueError("summarise: kind='rate' needs booleans (or 0/1)")
    return kind


def _spread(values: np.ndarray) -> float | None:
    return float(values.std(ddof=1)) if values.size >= MIN_SAMPLES else None


def _summary(mean: float | None, std: float | None, bounds: tuple[float, float] | None, n: int,
             interval: str) -> Summary:
    low, high = bounds if bounds is not None else (None, None)
    return {"mean": mean, "std": std, "ci95_low": low, "ci95_high": high, "n": n,
            "interval": interval if bounds is not None else "undefined"}


def _t_bounds(values: np.ndarray) -> tuple[float, float] | None:
    if values.size < MIN_SAMPLES:
        return None
    mean = float(values.mean())
    half = float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
    return mean - half, mean + half


def summarise(values: Iterable[float | bool | None], kind: Kind = "auto",
              value_range: ValueRange | None = None) -> Summary:
    """Mean, sample std and 95 % interval of the present values (None and NaN are left out;
    ``n`` says how many values the summary rests on).

    A rate (``kind="rate"``, or all values booleans) gets the Wilson interval, a continuous
    metric the Student-t one, intersected with ``value_range`` where given (``"student-t-in-range"``;
    values outside it are an error); ``interval`` names which, or ``"undefined"`` below 2 values
    (then the bounds and the std are None).
    """
    present = [v for v in values if _present(v)]
    resolved = _resolve(present, kind)
    finite = np.array([float(v) for v in present])
    n = int(finite.size)
    mean = float(finite.mean()) if n else None
    if resolved == "rate":
        bounds = wilson_interval(int(finite.sum()), n) if n >= MIN_SAMPLES else None
        return _summary(mean, _spread(finite), bounds, n, "wilson")
    if value_range is None:
        return _summary(mean, _spread(finite), _t_bounds(finite), n, "student-t")
    lowest, highest = value_range
    if n and not (lowest <= finite.min() and finite.max() <= highest):
        raise ValueError(f"summarise: values in [{finite.min()}, {finite.max()}] outside their range "
                         f"[{lowest}, {highest}]")
    bounds = _t_bounds(finite)
    if bounds is not None:
        bounds = (max(bounds[0], lowest), min(bounds[1], highest))
    return _summary(mean, _spread(finite), bounds, n, "student-t-in-range")


def paired_difference(treatment: Sequence[float | bool | None], control: Sequence[float | bool | None],
                      kind: Kind = "auto") -> Summary:
    """Summary of ``treatment - control`` over paired values (same seed and episode); a pair
    with a missing side is left out.

    Rates (booleans on both sides, or ``kind="rate"``) get Newcombe's paired interval, continuous
    values the Student-t interval on the differences; ``std`` is the differences' sample std.
    """
    if len(treatment) != len(control):
        raise ValueError("paired_difference needs the same number of values on both sides")
    pairs = [(a, b) for a, b in zip(treatment, control) if _present(a) and _present(b)]
    resolved = _resolve([v for pair in pairs for v in pair], kind)
    differences = np.array([float(a) - float(b) for a, b in pairs])
    n = int(differences.size)
    if resolved == "continuous":
        return summarise(differences, "continuous")
    mean = float(differences.mean()) if n else None
    table = [sum(1 for a, b in pairs if bool(a) is x and bool(b) is y)
             for x, y in ((True, True), (True, False), (False, True), (False, False))]
    bounds = newcombe_paired_interval(*table) if n >= MIN_SAMPLES else None
    return _summary(mean, _spread(differences), bounds, n, "newcombe-paired")


def paired_relative_change(treatment: Sequence[float | bool | None],
                           control: Sequence[float | bool | None]) -> Summary:
    """``100 (mean(treatment) / mean(control) - 1)``, in percent, over paired values (a pair with a
    missing side is left out; booleans count as 0/1), e.g. "the squared loss lowers the driving
    score by 15 %".

    The interval is the delta method's for a ratio of paired means: with R the ratio and C̄ the
    control's mean, each pair's linearised value z = (treatment - R control) / C̄ has mean 0 and
    Var(R) ≈ var(z) / n, so R gets the Student-t interval of z (n - 1 degrees of freedom; ``std``
    is 100 std(z)). The pairing enters through the covariance inside var(z). Undefined below 2
    pairs; the mean is None where the control's mean is 0.
    """
    if len(treatment) != len(control):
        raise ValueError("paired_relative_change needs the same number of values on both sides")
    pairs = np.array([(float(a), float(b)) for a, b in zip(treatment, control) if _present(a) and _present(b)],
                     dtype=float).reshape(-1, 2)
    n = len(pairs)
    control_mean = float(pairs[:, 1].mean()) if n else 0.0
    if control_mean == 0.0:
        return _summary(None, None, None, n, "delta-method-ratio")
    ratio = float(pairs[:, 0].mean()) / control_mean
    linearised = (pairs[:, 0] - ratio * pairs[:, 1]) / control_mean
    bounds = _t_bounds(linearised)  # around z's mean, 0 up to rounding
    if bounds is not None:
        bounds = (100.0 * (ratio - 1.0 + bounds[0]), 100.0 * (ratio - 1.0 + bounds[1]))
    spread = _spread(linearised)
    return _summary(100.0 * (ratio - 1.0), None if spread is None else 100.0 * spread, bounds, n,
                    "delta-method-ratio")


def summarise_rows(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str],
                   value_ranges: Mapping[str, ValueRange] = {}) -> dict[str, Summary]:
    """Each metric summarised over the per-episode rows (a column of booleans is a rate); a metric
    of ``value_ranges`` gets its continuous interval intersected with its range."""
    return {name: summarise((row.get(name) for row in rows), value_range=value_ranges.get(name))
            for name in metrics}


def summarise_seeds(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str],
                    value_ranges: Mapping[str, ValueRange] = {}) -> dict[str, Summary]:
    """Each metric summarised with the training seed as the unit: the mean over each seed's
    episodes (``row["seed"]``; a rate as a fraction), then mean, std and the Student-t interval over
    those seed means (``n``: the seeds with a present value), intersected with the metric's range
    (``value_ranges``; a rate's is [0, 1])."""
    by_seed: dict[int, list[Mapping[str, Any]]] = {}
    for row in rows:
        by_seed.setdefault(int(row["seed"]), []).append(row)
    summaries: dict[str, Summary] = {}
    for name in metrics:
        present = [row[name] for row in rows if _present(row.get(name))]
        value_range = (0.0, 1.0) if _resolve(present, "auto") == "rate" else value_ranges.get(name)
        means = np.array([mean for _, seed_rows in sorted(by_seed.items())
                          if (mean := summarise(row.get(name) for row in seed_rows)["mean"]) is not None], float)
        bounds = _t_bounds(means)
        if bounds is not None and value_range is not None:
            bounds = (max(bounds[0], value_range[0]), min(bounds[1], value_range[1]))
        summaries[name] = _summary(float(means.mean()) if means.size else None, _spread(means), bounds,
                                   int(means.size), "student-t-over-seeds")
    return summaries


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
    """``value`` as JSON-ready data: arrays to lists, NumPy scalars to numbers, NaN/inf to None; a
    dataclass as its fields, or as its ``as_record()`` where it defines one (a ``Scenario``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        if callable(getattr(value, "as_record", None)):
            return plain(value.as_record())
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
    """``document`` with every ``timing`` and ``created`` field removed, and the report's record
    (drawn from the rest, its title page holding the date and commit), for comparing runs."""
    if isinstance(document, Mapping):
        return {k: without_timing(v) for k, v in document.items() if k not in ("timing", "created", "report")}
    if isinstance(document, list):
        return [without_timing(v) for v in document]
    return document


def load_schema() -> dict:
    """The results schema, its world names those of the registry."""
    schema = json.loads(SCHEMA_PATH.read_text())
    schema["properties"]["worlds"]["propertyNames"]["enum"] = list(WORLDS)
    return schema


def validate(document: Mapping[str, Any]) -> None:
    """Raise ``jsonschema.ValidationError`` when ``document`` does not follow the schema."""
    import jsonschema

    jsonschema.validate(document, load_schema())
