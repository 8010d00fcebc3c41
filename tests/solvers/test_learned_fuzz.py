"""Hostile instances and checkpoints for the learned methods of ``python -m solvers`` (in this process).

All seven methods that need ``--model`` and ``qp`` with one, on the smoke checkpoints of the robot
world (tests/learned_fixtures.py), each with its own checkpoint or another method's; instances of
either world with every field given values of every JSON type, observation fields included
(tests/hostile.py). Each case ends in one line with exit 2 or a plan with a status.
"""

from __future__ import annotations

from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcil_opt import RobotWorld
from dcil_opt.training import save_checkpoint

from ..hostile import DRIVING, ROBOT, check_cli, mutated_instances
from ..learned_fixtures import trained

# Method -> the checkpoint it is meant to take (dkm-corr runs a DKM model, the hybrids DCIL's).
CHECKPOINT_OF = {"il": "il", "sl": "sl", "dkm": "dkm", "dkm-corr": "dkm", "dcil": "dcil", "hybrid": "dcil",
                 "hybrid-soft": "dcil", "hybrid-fatrop": "dcil", "qp": "dkm"}
FUZZ = settings(max_examples=160, deadline=timedelta(seconds=60), derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
OBSERVATION_FIELDS = ("measurement", "image", "image_px_per_m", "image_ego_row")


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, str]:
    """Smoke checkpoints of the robot world, by training method."""
    folder = tmp_path_factory.mktemp("models")
    paths = {}
    for method in sorted(set(CHECKPOINT_OF.values())):
        policy, log = trained("robot", method)
        paths[method] = str(folder / f"{method}.pt")
        save_checkpoint(paths[method], policy, RobotWorld(), log)
    return paths


def robot_with_observation() -> dict:
    """The robot base with an explicit observation at the smoke raster (48 px, 48 / 12.8 px/m)."""
    return {**ROBOT, "measurement": [0.0, 0.0, 8.0, 0.0], "image": [[[0.0] * 48 for _ in range(48)]],
            "image_px_per_m": 48 / 12.8}


@FUZZ
@given(method=st.sampled_from(sorted(CHECKPOINT_OF)), own_checkpoint=st.integers(0, 4),
       data=st.one_of(mutated_instances(ROBOT), mutated_instances(robot_with_observation()),
                      mutated_instances(DRIVING, OBSERVATION_FIELDS)),
       other=st.sampled_from(["il", "sl", "dkm", "dcil"]), out=st.booleans())
def test_cli_learned_methods_on_mutated_instances(checkpoints, method, own_checkpoint, data, other, out, tmp_path,
                                                  capsys):
    model = checkpoints[CHECKPOINT_OF[method] if own_checkpoint else other]  # 1 in 5: maybe another's
    plan = check_cli([method, "--model", model, "--time-limit", "10"], data, tmp_path, capsys, out)
    if plan is not None and method in ("hybrid", "hybrid-soft", "hybrid-fatrop", "qp"):
        assert plan["fallback_used"] == (plan["status"] == "fallback")
