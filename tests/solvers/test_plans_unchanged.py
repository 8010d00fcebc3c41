"""Driving IPOPT plans equal those of the code before the closest-segment speed-up (≤ 1e-6).

``data/driving_plans_6e91479.json`` holds the hard and soft IPOPT plans of the first step of three
test-town routes (100 m), solved at commit 6e91479, where every segment's signed distance was
evaluated and the closest one's kept (its derivatives went through all of them).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from solvers import make_planner
from solvers.base import plan_vector
from studies.framework.episodes import environment
from studies.worlds import study_world

REFERENCE = json.loads((Path(__file__).parent / "data" / "driving_plans_6e91479.json").read_text())


@pytest.mark.parametrize("method", sorted(REFERENCE["plans"]))
def test_driving_plans_are_those_before_the_speed_up(method):
    planner = make_planner(method)
    for route, expected in zip(REFERENCE["routes"], REFERENCE["plans"][method]):
        env = environment(study_world("driving").test_scenario(route, length_m=REFERENCE["route_length_m"]))
        instance = env.instance(env.initial_state(), env.initial_control(), 0.0)
        plan = planner.plan(instance)
        assert plan.status.value == expected["status"]
        assert np.abs(plan_vector(instance.world.nlp(), plan) - np.array(expected["y"])).max() <= 1e-6
