"""The five studies end to end on the smoke profile: outputs, schema, PDF, CLI errors (a second run giving
the same results: tests/studies/test_kill.py, whose reruns compare with these smoke runs)."""

from __future__ import annotations

import json
import subprocess
import sys

import pypdf
import pytest

from dcil_opt.methods import PLANNER_METHODS, TRAINED_METHODS
from reports import method_label
from studies import closed_loop, infeasible_start, loss_ablation, runtime
from studies.framework.episodes import MODEL_OF
from studies.framework.pairing import key_metrics
from studies.framework.results import validate
from studies.framework.runner import ALL_WORLDS
from studies.worlds import study_world

from .conftest import STUDIES

@pytest.mark.parametrize("name", list(STUDIES))
def test_smoke_study_writes_every_output(smoke_runs, name):
    out = smoke_runs[name]
    result = json.loads((out / "results.json").read_text())
    validate(result)
    assert result["study"] == name and result["profile"] == "smoke" and result["seeds"] == [0]
    assert json.loads((out / "config.json").read_text())["study"] == name
    tables = sorted(p.stem for p in (out / "tables").glob("*.tex"))
    assert tables and tables == sorted(p.stem for p in (out / "tables").glob("*.csv"))
    figures = sorted((out / "figures").glob("*.pdf"))
    assert figures
    reader = pypdf.PdfReader(out / "report.pdf")
    assert len(reader.pages) == 1 + len(tables) + len(figures)  # title page, then one page per item
    title = reader.pages[0].extract_text()
    assert name in title and "planner errors" in title and "git commit" in title
    for figure in figures:  # vector figures: no raster images embedded
        for page in pypdf.PdfReader(figure).pages:
            objects = (page.get("/Resources") or {}).get("/XObject") or {}
            assert not any(objects[k].get_object().get("/Subtype") == "/Image" for k in objects)
    for world in result["worlds"].values():
        for entry in world["methods"].values():
            assert entry["episodes"] and all(s["n"] >= 0 for s in entry["metrics"].values())


def test_infeasible_start_reports_hard_ipopt_failing(smoke_runs):
    result = json.loads((smoke_runs["infeasible_start"] / "results.json").read_text())
    assert set(result["worlds"]) == set(ALL_WORLDS)
    for world in result["worlds"]:
        methods = result["worlds"][world]["methods"]
        assert set(methods) == set(PLANNER_METHODS)
        ipopt = methods["ipopt"]
        assert ipopt["metrics"]["first_step_infeasible"]["mean"] == 1.0  # reported, never replaced
        assert all(row["first_status"] == "infeasible" for row in ipopt["episodes"])
        assert all(row["start_violation_m"] > 0 for row in ipopt["episodes"])  # the starts really are infeasible
        soft = methods["ipopt-soft"]
        assert soft["metrics"]["first_step_failed"]["mean"] == 0.0
    # Every world's training configuration is recorded (the third world's once went missing).
    assert set(result["config"]["training"]) == {f"{w}/{m}" for w in ALL_WORLDS for m in TRAINED_METHODS}


@pytest.mark.parametrize("study", [closed_loop, infeasible_start])
def test_methods_runs_those_methods_and_trains_only_their_models(study, study_cache, smoke_runs, tmp_path):
    # hybrid plans with DCIL's model and qp (optionally) with DKM's: only those two are trained.
    out = tmp_path / "subset"
    argv = ["--profile", "smoke", "--out", str(out), "--cache", str(study_cache), "--quiet", "--executor", "serial",
            "--worlds", "robot", "--methods", "hybrid", "ipopt", "qp"]
    assert study.main(argv) == 0
    result = json.loads((out / "results.json").read_text())
    validate(result)
    expected = ["ipopt", "qp", "hybrid"]  # in the catalogue's order, whatever the flag's
    assert list(result["worlds"]["robot"]["methods"]) == (["expert"] if study is closed_loop else []) + expected
    assert sorted(key.split("/")[-1] for key in result["config"]["models"]) == ["dcil", "dkm"]
    # The same episodes as the full smoke run's for these methods (same models, from the cache).
    full = json.loads((smoke_runs[study.__name__.split(".")[-1]] / "results.json").read_text())
    for method in expected:
        rows = lambda doc: [{k: v for k, v in row.items() if k != "timing"}  # noqa: E731
                            for row in doc["worlds"]["robot"]["methods"][method]["episodes"]]
        assert rows(result) == rows(full)


def test_infeasible_start_without_the_papers_figure_methods_draws_the_ones_it_ran(study_cache, tmp_path):
    # The robustness figure shows ipopt, ipopt-soft and DCIL; a run of none of them once crashed there.
    out = tmp_path / "learners"
    argv = ["--profile", "smoke", "--out", str(out), "--cache", str(study_cache), "--quiet", "--executor", "serial",
            "--worlds", "robot", "--methods", "il", "qp"]
    assert infeasible_start.main(argv) == 0
    assert (out / "figures" / "robustness_robot.pdf").exists()
    assert list(json.loads((out / "results.json").read_text())["worlds"]["robot"]["methods"]) == ["qp", "il"]


def test_methods_refuses_an_unknown_method_in_one_line(capsys):
    assert closed_loop.main(["--profile", "smoke", "--methods", "ipopt", "magic"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "--methods" in err


def test_loss_ablation_pairs_both_norms(smoke_runs):
    result = json.loads((smoke_runs["loss_ablation"] / "results.json").read_text())
    assert set(result["worlds"]) == set(ALL_WORLDS)
    for world in result["worlds"]:
        assert set(result["worlds"][world]["methods"]) == {"sl/unsquared", "sl/squared", "dcil/unsquared",
                                                           "dcil/squared"}
        for method in ("sl", "dcil"):
            differences = result["comparisons"]["squared_minus_unsquared"][world][method]
            assert all(d["n"] == 1 for d in differences["over_pairs"].values())
            # One pair and one seed: every interval is undefined, never of zero width.
            assert all(d["interval"] == "undefined" for part in ("over_pairs", "over_seeds", "relative_over_pairs",
                                                                "relative_over_seeds") for d in differences[part].values())
        curves = result["comparisons"]["training_curves"][world]
        assert set(curves) == {"sl/unsquared", "sl/squared", "dcil/unsquared", "dcil/squared"}


def test_training_curves_of_seeds_that_ran_different_epochs_share_the_epochs_they_all_ran():
    curves = {"sl/unsquared": {"0": {"epoch": [1, 2, 3], "val_loss": [3.0, 2.0, 1.0], "val_violation": [0.3, 0.2, 0.1]},
                               "1": {"epoch": [1, 2], "val_loss": [5.0, 4.0], "val_violation": [0.5, 0.4]}}}
    loss, violation = (series for _, (series,) in loss_ablation._curve_figure(curves).panels)
    assert list(loss.x) == [1, 2] and list(loss.y) == [4.0, 3.0] and list(loss.band[1]) == [5.0, 4.0]
    assert list(violation.y) == pytest.approx([0.4, 0.3])


def test_closed_loop_has_the_paper_tables(smoke_runs):
    out = smoke_runs["closed_loop"]
    assert (out / "tables" / "table1_robot.tex").exists() and (out / "tables" / "table2_driving.tex").exists()
    result = json.loads((out / "results.json").read_text())
    assert "expert" in result["worlds"]["robot"]["methods"]
    assert "red_light_per_km" in result["worlds"]["driving"]["methods"]["dcil"]["aggregate"]


def test_closed_loop_writes_the_short_tables_beside_the_papers_values(smoke_runs):
    out = smoke_runs["closed_loop"]
    result = json.loads((out / "results.json").read_text())
    for world, paper_dcil in (("robot", "100 / 0"), ("driving", "96 / 97.4")):
        rows = [line.split(" | ") for line in (out / "tables" / f"closed_loop_short_{world}.md").read_text().splitlines()
                if line.startswith("| ") and not line.startswith("| method")]
        shown = {cells[0].lstrip("| "): cells for cells in rows}
        methods = result["worlds"][world]["methods"]
        assert set(shown) == {method_label(method) for method in methods}
        rate = study_world(world).summary_columns[0][1]
        summary = methods["dcil"]["metrics"][rate]
        # A level: no sign; the rate in % with its interval (undefined over the smoke run's one
        # episode); the paper's row beside it.
        interval = ("n/a" if summary["ci95_low"] is None else
                    f"{100 * summary['ci95_low']:.1f}, {100 * summary['ci95_high']:.1f}")
        assert shown["DCIL"][1] == f"{100 * summary['mean']:.1f} [{interval}]"
        assert shown["DCIL"][3].rstrip(" |") == paper_dcil and shown["expert"][3].rstrip(" |") == "–"


def test_closed_loop_pairs_every_trained_planner_against_dcil(smoke_runs):
    out = smoke_runs["closed_loop"]
    result = json.loads((out / "results.json").read_text())
    comparisons = result["comparisons"]["dcil_minus_method"]
    assert set(comparisons) == set(ALL_WORLDS)
    for world, compared in comparisons.items():
        methods = result["worlds"][world]["methods"]
        assert set(compared) == {m for m in methods if m in MODEL_OF} - {"dcil"}  # not the expert nor ipopt
        assert (out / "tables" / f"closed_loop_{world}_against_dcil.tex").exists()
        reference = {(r["seed"], r["episode_id"]): r for r in methods["dcil"]["episodes"]}
        for method, comparison in compared.items():
            other = {(r["seed"], r["episode_id"]): r for r in methods[method]["episodes"]}
            assert set(comparison["over_pairs"]) == set(comparison["over_seeds"]) == set(key_metrics(world))
            for metric, summary in comparison["over_pairs"].items():
                pairs = [(reference[k][metric], other[k][metric]) for k in sorted(reference.keys() & other.keys())
                         if reference[k][metric] is not None and other[k][metric] is not None]
                assert summary["n"] == len(pairs) > 0
                assert summary["mean"] == pytest.approx(sum(float(a) - float(b) for a, b in pairs) / len(pairs))
                # One seed: its difference of the means is the pairs' mean difference; no interval over 1 seed.
                assert comparison["per_seed"][metric] == [pytest.approx(summary["mean"])]
                assert comparison["over_seeds"][metric]["interval"] == "undefined"


def test_runtime_prints_every_ratio(smoke_runs):
    result = json.loads((smoke_runs["runtime"] / "results.json").read_text())
    ratios = result["comparisons"]["timing"]["ratios"]
    assert set(ratios) == set(runtime.TARGETS) | {runtime.PARALLEL_RATIO}
    assert all(r["verdict"] == "meets" or r["verdict"].startswith("misses") for r in ratios.values())
    # The speed-up is timed on closed_loop's own evaluation phase: every episode it runs, both arms.
    closed = json.loads((smoke_runs["closed_loop"] / "results.json").read_text())
    episodes = sum(len(entry["episodes"]) for world in runtime.WORLDS
                   for entry in closed["worlds"][world]["methods"].values())
    speedup = ratios[runtime.PARALLEL_RATIO]
    assert speedup["episodes"] == episodes
    assert speedup["measured"] == pytest.approx(speedup["wall_s"]["1"] / speedup["wall_s"]["2"])


def test_the_speedup_at_the_default_profile_times_every_fourth_start_of_each_world():
    starts = [study_world("robot").scenario(seed) for seed in range(30)] + \
             [study_world("driving").scenario(seed) for seed in range(12)]
    kept = runtime.every_kth_start(starts, runtime.PARALLEL_EVERY["default"])
    # 8 of the 30 robot episodes and 3 of the 12 routes: with 13 methods and the expert, 154 episodes.
    assert [(s.world, s.seed) for s in kept] == [("robot", seed) for seed in range(0, 30, 4)] + \
           [("driving", seed) for seed in (0, 4, 8)]
    assert runtime.every_kth_start(starts, 1) == starts
    with pytest.raises(ValueError, match="k must be >= 1"):
        runtime.every_kth_start(starts, 0)


def test_worlds_narrows_a_study_to_one_world(smoke_runs, study_cache, tmp_path):
    """``--worlds robot``: the robot rows of the full run (its models are cached), no driving at all;
    runtime, which needs both worlds, has no such flag."""
    code = closed_loop.main(["--profile", "smoke", "--out", str(tmp_path), "--cache", str(study_cache), "--quiet",
                             "--executor", "serial", "--worlds", "robot"])
    assert code == 0
    narrowed = json.loads((tmp_path / "results.json").read_text())
    full = json.loads((smoke_runs["closed_loop"] / "results.json").read_text())
    assert set(narrowed["worlds"]) == {"robot"}
    assert all(s["world"] == "robot" for s in narrowed["config"]["scenarios"])
    assert narrowed["worlds"]["robot"]["methods"].keys() == full["worlds"]["robot"]["methods"].keys()
    for method, entry in narrowed["worlds"]["robot"]["methods"].items():
        assert entry["metrics"] == full["worlds"]["robot"]["methods"][method]["metrics"]
    assert runtime.main(["--worlds", "robot"]) == 2


@pytest.mark.parametrize("arguments, field", [
    (["--seeds", "0"], "--seeds"), (["--profile", "huge"], "--profile"), (["--executor", "cluster"], "--executor"),
    (["--workers", "0"], "--workers"),
])
def test_bad_flags_exit_2_with_one_line(arguments, field, capsys):
    assert infeasible_start.main(arguments) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and field in error


def test_out_that_is_a_file_is_a_usage_error(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert loss_ablation.main(["--out", str(target)]) == 2
    assert "--out" in capsys.readouterr().err


def test_help_documents_every_flag():
    text = subprocess.run([sys.executable, "-m", "studies.infeasible_start", "--help"], capture_output=True,
                          text=True, check=True).stdout
    for flag in ("--profile", "--out", "--seeds", "--executor", "--workers", "--device", "--cache", "--quiet",
                 "--dry-run"):
        assert flag in text
