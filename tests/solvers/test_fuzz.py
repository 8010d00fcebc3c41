"""Hostile instances thrown at ``python -m solvers`` (run in this process) and at the planners.

Every field of a robot and a driving instance gets values of every JSON type (tests/hostile.py).
Each case must end in one of two ways: one line ``error: FIELD: ...`` with exit 2, or a plan with
one of the SolveStatus values (exit 0), written whole or not at all. Never a traceback, never a
hang: every CLI call runs under ``--time-limit`` and hypothesis's deadline.
"""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcil_opt import InstanceError, Observation, ProblemInstance, SolveStatus, parse_instance
from solvers import make_planner
from solvers.cli import main

from ..hostile import ANY_JSON, DRIVING, NUMBERS, ROBOT, STATUSES, check_cli, mutated_instances
from ..learned_fixtures import trained

DIRECT_METHODS = ["ipopt", "ipopt-soft", "qp"]
FUZZ = dict(deadline=timedelta(seconds=60), derandomize=True,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
# A new structure (another horizon, more segments) can take seconds to build: past this the CLI
# answers with a time_limit plan, which is one of the outcomes the cases check.
TIME_LIMIT = ["--time-limit", "3"]


@pytest.fixture(scope="module")
def compiled_structures(tmp_path_factory) -> None:
    """Each direct method run once on both bases, so that the cases find the default structures
    built (a driving one takes seconds, longer than the cases' time limit)."""
    path = tmp_path_factory.mktemp("warm") / "instance.json"
    for base in (ROBOT, DRIVING):
        path.write_text(json.dumps(base))
        for method in DIRECT_METHODS:
            with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
                assert main([method, "--instance", str(path)]) == 0


@settings(max_examples=300, **FUZZ)
@given(data=mutated_instances(ROBOT), method=st.sampled_from(DIRECT_METHODS), out=st.booleans())
def test_cli_on_mutated_robot_instances(compiled_structures, data, method, out, tmp_path, capsys):
    check_cli([method, *TIME_LIMIT], data, tmp_path, capsys, out)


@settings(max_examples=150, **FUZZ)
@given(data=mutated_instances(DRIVING), method=st.sampled_from(DIRECT_METHODS), out=st.booleans())
def test_cli_on_mutated_driving_instances(compiled_structures, data, method, out, tmp_path, capsys):
    check_cli([method, *TIME_LIMIT], data, tmp_path, capsys, out)


@settings(max_examples=40, **FUZZ)
@given(data=mutated_instances(ROBOT), image=st.sampled_from(["ok", "nan", "shape"]))
def test_learned_planners_on_hostile_robot_instances(data, image):
    policy, _ = trained("robot", "dcil")
    network = policy.config.network
    try:
        instance = parse_instance(data)
    except InstanceError as error:
        assert error.field
        return
    shape = (network.image_channels, network.image_size, network.image_size)
    pixels = {"ok": np.zeros(shape, np.float32), "nan": np.full(shape, np.nan, np.float32),
              "shape": np.zeros((1, 5, 5), np.float32)}[image]
    measurement = np.zeros(policy.measurement_size)  # the whole measurement; the network may see fewer
    observation = Observation(pixels, measurement, policy.observation_spec.px_per_m)  # drawn at the model's raster
    instance = ProblemInstance(instance.world, instance.parameters, observation)
    for method in ("dcil", "hybrid", "qp"):
        try:
            plan = make_planner(method, policy=policy).plan(instance)
        except ValueError as error:  # a wrong image shape or another structure (e.g. 4 obstacles): named
            assert ("image" in str(error) and image == "shape") or "world its checkpoint was trained for" in str(error)
            continue
        assert plan.status.value in STATUSES
        if plan.status.is_success:
            assert np.all(np.isfinite(plan.states)) and np.all(np.isfinite(plan.controls))
        if image == "nan":
            assert plan.status is SolveStatus.NUMERICAL_ERROR


@st.composite
def command_lines(draw, folder: Path) -> list[str]:
    """The CLI's flags with hostile values; the instance itself is the valid robot base."""
    methods = st.one_of(st.sampled_from(DIRECT_METHODS + ["dcil", "hybrid", "IPOPT", "", "--instance"]),
                        st.text(max_size=6))
    values = st.one_of(st.sampled_from(["0", "-1", "nan", "inf", "1e400", "9" * 5000, "0.5", "", "\x00"]),
                       st.text(max_size=6), st.sampled_from([str(folder), str(folder / "missing" / "x"),
                                                             str(folder / "warm.json"), "/"]))
    argv = [draw(methods), "--instance", str(folder / "instance.json")]
    for _ in range(draw(st.integers(0, 3))):
        argv += [draw(st.sampled_from(["--time-limit", "--warm-start", "--model", "--out", "--instance", "--bogus",
                                       "--time"])), draw(values)]
    return argv


@settings(max_examples=150, **FUZZ)
@given(data=st.data(), warm=st.one_of(ANY_JSON, st.builds(
    lambda states, controls: {"states": states, "controls": controls},
    st.lists(st.lists(NUMBERS, max_size=4), max_size=12), st.lists(st.lists(NUMBERS, max_size=3), max_size=11))))
def test_cli_flags_and_warm_starts(compiled_structures, data, warm, tmp_path, capsys):
    (tmp_path / "warm.json").write_text(json.dumps(warm, allow_nan=True))
    (tmp_path / "instance.json").write_text(json.dumps(ROBOT))
    argv = data.draw(command_lines(tmp_path))
    code = main(argv)
    captured = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and captured.out == ""
    elif "--out" not in argv:
        assert json.loads(captured.out)["status"] in STATUSES
