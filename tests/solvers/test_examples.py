"""The example instances of ``examples/``: each parses, ``examples/make_examples.py`` writes them
again byte for byte, and every planner of the catalogue solves each of them through the CLI's own
entry point, as examples/README.md tells a user to (the learned ones with a smoke-profile model of
the project's training command)."""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from dcil_opt import SolveStatus, instance_to_json, load_instance
from dcil_opt.methods import METHODS, PLANNER_METHODS, Family
from solvers.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
WORLDS = ("robot", "driving", "parking")
STATUSES = {status.value for status in SolveStatus}

# The models train once, on one worker (pytest-xdist), for every test of this file.
pytestmark = pytest.mark.xdist_group("examples")


def example(world: str) -> Path:
    return EXAMPLES / f"{world}.json"


@pytest.fixture(scope="session")
def model_of(tmp_path_factory):
    """``model_of(world, method)``: the checkpoint a smoke-profile run of the training command
    wrote for ``method`` in ``world`` (trained on first use, into this session's own cache; the
    model zoo is not looked in)."""
    from studies.tools.train import main as train  # python -m studies.tools.train

    root = tmp_path_factory.mktemp("example-models")

    @lru_cache(maxsize=None)
    def trained(world: str, method: str) -> Path:
        out = root / world
        argv = ["--world", world, "--method", method, "--profile", "smoke", "--out", str(out),
                "--cache", str(root / "cache"), "--retrain", "--quiet"]
        with contextlib.redirect_stdout(io.StringIO()):
            assert train(argv) == 0, f"training {method} ({world}) failed: {' '.join(argv)}"
        return out / f"{method}.pt"

    return trained


def cases() -> list[tuple[str, str | None]]:
    """(method, the trained method whose checkpoint it gets as --model, or None): a method that
    needs a model gets its trained one; the QP layer, whose model is optional, both ways (alone it
    corrects the held previous control)."""
    result = []
    for method in PLANNER_METHODS:
        spec = METHODS[method]
        if spec.trained_model is None or spec.model_optional:
            result.append((method, None))
        if spec.trained_model is not None:
            result.append((method, spec.trained_model))
    return result


@pytest.mark.parametrize("world", WORLDS)
def test_each_example_parses_and_is_the_first_step_of_an_unseen_scenario(world):
    instance = load_instance(example(world))
    assert instance.world.name == world
    data = json.loads(example(world).read_text())
    assert instance_to_json(instance) == data  # nothing is lost or defaulted in the file
    assert "observation" not in data  # a learned planner renders its own
    # The studies' first unseen test scenario (the solver benchmark's first step), at rest.
    from studies.worlds import study_world

    suite = study_world(world)
    env = suite.environment(suite.test_scenario(0, length_m=100.0))
    assert instance_to_json(env.instance(env.initial_state(), env.initial_control(), 0.0)) == data


def test_make_examples_writes_the_same_bytes(tmp_path):
    done = subprocess.run([sys.executable, "examples/make_examples.py", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{w}.json" for w in WORLDS)
    for world in WORLDS:
        assert (tmp_path / f"{world}.json").read_bytes() == example(world).read_bytes(), world


def test_the_readme_gives_every_method_with_its_model():
    """examples/README.md's commands (robot) are the catalogue's methods with their checkpoints."""
    command = re.compile(r"^python -m solvers (\S+) +--instance examples/robot\.json"
                         r"(?: +--model out/models/robot/(\S+)\.pt)?", re.MULTILINE)
    given = [(method, model or None) for method, model in command.findall((EXAMPLES / "README.md").read_text())]
    assert len(given) == len(set(given)) and set(given) == set(cases())


@pytest.mark.parametrize("world", WORLDS)
@pytest.mark.parametrize("method, model", [pytest.param(method, model, id=method + (f"+{model}.pt" if model else ""))
                                           for method, model in cases()])
def test_every_method_solves_every_example(world, method, model, model_of, capsys):
    """``python -m solvers METHOD --instance examples/WORLD.json [--model MODEL.pt]``, in this process."""
    spec = METHODS[method]
    argv = [method, "--instance", str(example(world))]
    if model:
        argv += ["--model", str(model_of(world, model))]
    assert main(argv) == 0, capsys.readouterr().err
    plan = json.loads(capsys.readouterr().out)
    instance = load_instance(example(world))
    nlp = instance.world.nlp()
    states, controls = np.asarray(plan["states"], float), np.asarray(plan["controls"], float)
    assert states.shape == (nlp.horizon + 1, nlp.dynamics.n_x)
    assert controls.shape == (nlp.horizon, nlp.dynamics.n_u)
    assert np.all(np.isfinite(states)) and np.all(np.isfinite(controls))
    np.testing.assert_allclose(states[0], instance.initial_state, atol=1e-6)
    assert plan["status"] in STATUSES
    assert isinstance(plan["fallback_used"], bool) and plan["violations"]
    if spec.family is Family.DIRECT:  # the examples are feasible first steps
        assert plan["status"] == SolveStatus.SOLVED.value and plan["max_violation"] <= 1e-6
