"""``python -m solvers METHOD --instance FILE.json`` (DESIGN §10)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dcil_opt import InstanceError, load_instance
from solvers.cli import main

ROBOT = {"world": "robot", "horizon": 10, "dt": 0.3, "state": [0.0, 0.0, 0.0],
         "previous_control": [0.0, 0.0], "obstacles": [[3.0, 0.5, 1.0]], "goal": [8.0, 0.0]}
WRONG_LANE = {"world": "driving", "state": [0.0, 4.0, 0.0, 5.0],
              "lane_left": [[-10, 2], [70, 2]], "lane_right": [[-10, -2], [70, -2]]}
ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, data, name="instance.json") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


@pytest.mark.parametrize("method", ["ipopt", "ipopt-soft", "qp"])
def test_solves_a_robot_instance(tmp_path, capsys, method):
    assert main([method, "--instance", str(write(tmp_path, ROBOT))]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["status"] == "solved"
    assert len(plan["states"]) == 11 and len(plan["controls"]) == 10
    assert set(plan["violations"]) >= {"control_bounds", "control_rate_bounds", "obstacles", "dynamics"}
    assert plan["fallback_used"] is False
    assert plan["max_violation"] <= 1e-3


def test_infeasible_is_a_plan_not_a_crash(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["ipopt", "--instance", str(write(tmp_path, WRONG_LANE)), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["status"] == "infeasible"
    assert main(["ipopt-soft", "--instance", str(write(tmp_path, WRONG_LANE))]) == 0
    soft = json.loads(capsys.readouterr().out)
    assert soft["status"] == "solved" and soft["diagnostics"]["slack_max"]["lane_corridor"] > 1.0


def test_qp_corrects_a_given_plan(tmp_path, capsys):
    instance = write(tmp_path, ROBOT)
    assert main(["ipopt", "--instance", str(instance), "--out", str(tmp_path / "ipopt.json")]) == 0
    assert main(["qp", "--instance", str(instance), "--warm-start", str(tmp_path / "ipopt.json")]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "solved"


@pytest.mark.parametrize("argv_tail, content, expected", [
    (["ipopt"], '{"world": "robot", "state": [0, NaN, 0], "goal": [1, 1]}', "state[1]"),
    (["ipopt"], '{"world": "robot", "state": [0, 0, 0], "goal": [1, Infinity]}', "goal[1]"),
    (["ipopt"], json.dumps(dict(ROBOT, obstacles=[[1, 1, -0.5]])), "obstacles[0][2]"),
    (["ipopt"], json.dumps(dict(ROBOT, state=[0, 0])), "state"),
    (["ipopt"], json.dumps(dict(ROBOT, world="mars")), "world"),
    (["ipopt"], '{"world": "robot", "state": [0, 0, 0],', "malformed JSON"),
    (["simulated-annealing"], json.dumps(ROBOT), "method"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv_tail, content, expected):
    path = write(tmp_path, content)
    assert main([*argv_tail, "--instance", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and lines[0].startswith("error: ")


def test_missing_arguments_and_files(tmp_path, capsys):
    assert main(["ipopt"]) == 2
    assert main(["ipopt", "--instance", str(tmp_path / "nope.json")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 2 and "--instance" in errors[0] and "nope.json" in errors[1]


def test_a_path_with_a_null_byte_is_a_usage_error_naming_its_flag(tmp_path, capsys):
    # Found by the flag fuzzer: open() and mkstemp() raise ValueError, not OSError, on such a path.
    good = write(tmp_path, ROBOT, "good.json")
    for flag, argv in (("--out", ["--instance", str(good), "--out", "plan\0.json"]),
                       ("--instance", ["--instance", "in\0.json"]),
                       ("--warm-start", ["--instance", str(good), "--warm-start", "w\0.json"])):
        assert main(["ipopt", *argv]) == 2
        assert capsys.readouterr().err.strip() == f"error: argument {flag}: the path contains a null byte"
    with pytest.raises(InstanceError, match="--instance: cannot read"):
        load_instance("in\0.json")


def test_real_process_exit_codes_and_no_traceback(tmp_path):
    bad = write(tmp_path, json.dumps(dict(ROBOT, obstacles=[[1, 1, -0.5]])))
    good = write(tmp_path, ROBOT, "good.json")
    failed = subprocess.run([sys.executable, "-m", "solvers", "ipopt", "--instance", str(bad)],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert failed.returncode == 2 and "Traceback" not in failed.stderr
    assert failed.stderr.strip() == "error: obstacles[0][2]: radius must be >= 0 m, got -0.5"
    solved = subprocess.run([sys.executable, "-m", "solvers", "ipopt", "--instance", str(good)],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert solved.returncode == 0 and json.loads(solved.stdout)["status"] == "solved"
