"""Shared fixtures: small instances of both worlds with known geometry; the count of
hypothesis-generated cases, printed at the end of the run."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import settings

from dcil_opt import DrivingWorld, RobotWorld

settings.register_profile("ci", deadline=None, max_examples=60, derandomize=True)
settings.load_profile("ci")

# Generated cases run per hypothesis test (every call of the test body, shrinking included).
GENERATED_CASES: dict[str, int] = {}


def _counting(test_id: str, inner):
    @functools.wraps(inner)
    def counted(*args, **kwargs):
        GENERATED_CASES[test_id] = GENERATED_CASES.get(test_id, 0) + 1
        return inner(*args, **kwargs)

    return counted


def pytest_collection_modifyitems(items) -> None:
    """Wrap the body of every hypothesis test (``test.hypothesis.inner_test``, the hook hypothesis
    offers plugins) so that each generated case is counted. Under pytest-xdist (the suite's
    ``-n``), the tests of the shared smoke runs go to one worker, which then runs them once."""
    for item in items:
        if "smoke_runs" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("smoke_runs"))
        handle = getattr(getattr(item, "obj", None), "hypothesis", None)
        if handle is not None and not getattr(handle.inner_test, "_counts_cases", False):
            handle.inner_test = _counting(item.nodeid, handle.inner_test)
            handle.inner_test._counts_cases = True


def pytest_sessionfinish(session) -> None:
    """An xdist worker hands its counts of generated cases to the controller (``workeroutput``)."""
    output = getattr(session.config, "workeroutput", None)
    if output is not None:
        output["generated_cases"] = dict(GENERATED_CASES)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error) -> None:
    """On the xdist controller: add a finished worker's counts of generated cases."""
    for test_id, count in getattr(node, "workeroutput", {}).get("generated_cases", {}).items():
        GENERATED_CASES[test_id] = GENERATED_CASES.get(test_id, 0) + count


def pytest_terminal_summary(terminalreporter) -> None:
    """One line: the generated cases of the run, and how many of them the hostile-input suites
    (test files named ``*fuzz*``) ran."""
    if GENERATED_CASES:
        total = sum(GENERATED_CASES.values())
        fuzz = sum(n for test_id, n in GENERATED_CASES.items() if "fuzz" in test_id.split("::")[0])
        terminalreporter.write_line(f"hypothesis: {total} generated cases in {len(GENERATED_CASES)} tests, "
                                    f"{fuzz} of them in the hostile-input suites (tests/**/*fuzz*.py)")


def straight_lane(y_centre: float = 0.0, half_width: float = 2.0, x_from: float = -10.0,
                  x_to: float = 70.0, n_points: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Left and right boundaries of a lane along +x (left boundary at larger y)."""
    xs = np.linspace(x_from, x_to, n_points)
    left = np.stack([xs, np.full_like(xs, y_centre + half_width)], axis=1)
    right = np.stack([xs, np.full_like(xs, y_centre - half_width)], axis=1)
    return left, right


@pytest.fixture
def robot_world() -> RobotWorld:
    return RobotWorld()


@pytest.fixture
def driving_world() -> DrivingWorld:
    return DrivingWorld()


@pytest.fixture
def robot_instance(robot_world):
    """Start at the origin facing +x, goal 8 m ahead, one obstacle slightly off the straight path."""
    return robot_world.instance([0.0, 0.0, 0.0], [8.0, 0.5], [[3.0, 0.3, 0.8]], previous_control=[0.5, 0.0])


@pytest.fixture
def driving_instance(driving_world):
    left, right = straight_lane()
    return driving_world.instance([0.0, 0.0, 0.0, 5.0], left, right, previous_control=[0.0, 0.0])


@pytest.fixture
def wrong_lane_instance(driving_world):
    """The car on the opposite lane's centre (4 m left of its lane's centre)."""
    left, right = straight_lane()
    return driving_world.instance([0.0, 4.0, 0.0, 5.0], left, right, previous_control=[0.0, 0.0])


@pytest.fixture(scope="session")
def study_cache(tmp_path_factory):
    """One data-set and model cache for every study test (models train once per session)."""
    return tmp_path_factory.mktemp("study-cache")
