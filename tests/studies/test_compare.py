"""studies.tools.compare: two arms of diagnose documents, paired over episodes and over training seeds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from studies.framework.results import paired_difference, paired_relative_change, summarise
from studies.tools import compare

# Successes of 4 routes per seed: the treatment completes more at seeds 0 and 1, fewer at seed 2.
TREATMENT = {0: [True, True, True, False], 1: [True, True, False, False], 2: [False, False, False, False]}
CONTROL = {0: [True, False, False, False], 1: [False, False, False, False], 2: [True, False, False, False]}


def _document(path, seed: int, successes: list[bool], label: str = "dcil/dagger"):
    rows = [{"episode_id": f"route{i}", "success": ok, "driving_score": 90.0 if ok else 30.0 + 5 * i,
             "outcome": "goal" if ok else "collision", "failure": "goal" if ok else "left_lane_in_curve"}
            for i, ok in enumerate(successes)]
    path.write_text(json.dumps({"flags": {"world": "driving", "seed": seed}, "rows": {label: rows, "expert": rows}}))
    return str(path)


def _arms(tmp_path):
    treatment = [_document(tmp_path / f"t{s}.json", s, v) for s, v in TREATMENT.items()]
    control = [_document(tmp_path / f"c{s}.json", s, v) for s, v in CONTROL.items()]
    return treatment, control


def test_the_comparison_pairs_episodes_and_seeds(tmp_path, capsys):
    treatment, control = _arms(tmp_path)
    out = tmp_path / "comparison.json"
    assert compare.main(["--treatment", *treatment, "--control", *control, "--label", "dcil/dagger",
                         "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    flat = lambda arm: [v for s in sorted(arm) for v in arm[s]]  # noqa: E731
    pooled = document["treatment"]["pooled"]["success"]
    assert pooled == pytest.approx(summarise(flat(TREATMENT)))
    assert document["treatment"]["rate_per_seed"] == pytest.approx([0.75, 0.5, 0.0])
    over_seeds = document["treatment"]["over_seeds"]["success"]
    rates = np.array([0.75, 0.5, 0.0])
    assert over_seeds["n"] == 3 and over_seeds["mean"] == pytest.approx(rates.mean())
    difference = document["difference"]["success"]
    assert difference["over_pairs"] == pytest.approx(paired_difference(flat(TREATMENT), flat(CONTROL)))
    per_seed = np.array([0.5, 0.5, -0.25])
    assert difference["per_seed"] == pytest.approx(per_seed)
    half = stats.t.ppf(0.975, 2) * per_seed.std(ddof=1) / math.sqrt(3)
    assert difference["over_seeds"]["ci95_low"] == pytest.approx(max(-1.0, per_seed.mean() - half))
    assert difference["over_seeds"]["ci95_high"] == pytest.approx(min(1.0, per_seed.mean() + half))
    assert document["difference"]["pairs"] == 12 and document["difference"]["seeds"] == [0, 1, 2]
    assert difference["relative_over_pairs"] == pytest.approx(paired_relative_change(flat(TREATMENT), flat(CONTROL)))
    # The control's rates per seed are 0.25, 0 and 0.25: seed 1 has no relative change (null in JSON).
    relative = difference["relative_per_seed"]
    assert relative[0] == pytest.approx(100 * (0.75 / 0.25 - 1)) and relative[1] is None
    assert relative[2] == pytest.approx(-100.0) and difference["relative_over_seeds"]["n"] == 2
    printed = capsys.readouterr().out
    assert "success per seed [%]: 75, 50, 0" in printed and "over the seeds" in printed


def test_only_shared_pairs_are_compared(tmp_path):
    treatment, control = _arms(tmp_path)
    out = tmp_path / "comparison.json"
    assert compare.main(["--treatment", *treatment, "--control", *control[:2], "--label", "dcil/dagger",
                         "--out", str(out)]) == 0
    difference = json.loads(out.read_text())["difference"]
    assert difference["pairs"] == 8 and difference["seeds"] == [0, 1]
    assert compare.main(["--treatment", treatment[2], "--control", *control[:2], "--label", "dcil/dagger"]) == 2


@pytest.mark.parametrize("case, message", [
    ("missing label", "no rows labelled 'sl'"),
    ("two documents of one seed", "training seed 0 is also that of"),
    ("not json", "not a readable diagnose document"),
    ("no flags", "no flags.seed"),
    ("unknown world", "flags.world 'moon'"),
])
def test_bad_input_names_the_file_and_field(tmp_path, capsys, case, message):
    treatment, control = _arms(tmp_path)
    label = "dcil/dagger"
    if case == "missing label":
        label = "sl"
    elif case == "two documents of one seed":
        treatment = [treatment[0], treatment[0]]
    elif case == "not json":
        (tmp_path / "t0.json").write_text("{")
    elif case == "unknown world":
        (tmp_path / "t0.json").write_text(json.dumps({"flags": {"world": "moon", "seed": 0}, "rows": {}}))
    elif case == "no flags":
        (tmp_path / "t0.json").write_text(json.dumps({"rows": {}}))
    assert compare.main(["--treatment", *treatment, "--control", *control, "--label", label]) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: --treatment") and message in error and "t0.json" in error


def _results_json(path, arm: dict[int, list[bool]], label: str = "dcil") -> str:
    """A study's results.json of the driving world holding ``arm``'s rows (every seed in one file)."""
    rows = [{"episode_id": f"route{i}", "seed": seed, "success": ok, "driving_score": 90.0 if ok else 30.0 + 5 * i,
             "outcome": "goal" if ok else "collision", "failure": "goal" if ok else "left_lane_in_curve"}
            for seed, successes in arm.items() for i, ok in enumerate(successes)]
    path.write_text(json.dumps({"study": "closed_loop", "worlds": {"driving": {"methods": {label: {"episodes": rows}}}}}))
    return str(path)


def test_a_studys_results_json_is_an_arm_of_every_seed(tmp_path):
    """Two commits' closed_loop results.json compared: the same pairs and numbers as the per-seed
    diagnose documents of the same rows."""
    from_documents, from_results = tmp_path / "documents.json", tmp_path / "results.json"
    treatment, control = _arms(tmp_path)
    assert compare.main(["--treatment", *treatment, "--control", *control, "--label", "dcil/dagger",
                         "--out", str(from_documents)]) == 0
    assert compare.main(["--treatment", _results_json(tmp_path / "t.json", TREATMENT),
                         "--control", _results_json(tmp_path / "c.json", CONTROL), "--label", "dcil",
                         "--out", str(from_results)]) == 0
    assert json.loads(from_results.read_text()) == json.loads(from_documents.read_text())
    two_worlds = tmp_path / "two.json"
    two_worlds.write_text(json.dumps({"worlds": {"robot": {}, "driving": {}}}))
    assert compare.main(["--treatment", str(two_worlds), "--control", str(tmp_path / "c.json"), "--label", "dcil"]) == 2
    assert compare.main(["--treatment", str(tmp_path / "t.json"), "--control", str(tmp_path / "c.json"),
                         "--label", "sl"]) == 2
