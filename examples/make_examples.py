"""Write the example planning instances: ``python examples/make_examples.py [--out DIR]``.

One instance per world (``robot.json``, ``driving.json``, ``parking.json``, in ``examples/`` unless
``--out`` names another folder): the first planning step of an unseen scenario of that world, the
step ``python -m solvers METHOD --instance FILE`` solves. The scenarios are the first unseen test
scenario of each world, as the studies pick them (``StudyWorld.test_scenario(0)``; the solver
benchmark's ``first_steps``):

- robot: the generator's episode at seed 900 000 (the studies' unseen episodes are offset past the
  data sets' seeds by ``MarginStartWorld.test_seed_offset``), the robot at its start at rest;
- driving: route 0 of 100 m in test town 0, the car at the route's start at rest;
- parking: the lot of seed 900 000 (offset as the robot's), the car at its start at rest.

Everything is seeded, so a second run writes the same bytes. Only the project's public packages are
used (``sims`` for the scenarios, ``dcil_opt`` for the instance format).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from dcil_opt import ProblemInstance, instance_to_json, parse_instance
from sims import DrivingEnvironment, DrivingEpisode, RobotEnvironment, generate_robot_episode
from sims.environment import Environment
from sims.parking import ParkingEnvironment, generate_parking_episode

HERE = Path(__file__).resolve().parent
# studies.worlds.base.MarginStartWorld.test_seed_offset: the unseen robot and parking episodes'
# seeds start here (the data sets use the seeds below it).
TEST_SEED_OFFSET = 900_000
SCENARIO_INDEX = 0  # the first unseen scenario of each world
DRIVING_ROUTE_LENGTH_M = 100.0  # the solver benchmark's test-town routes
DRIVING_TEST_TOWN = "test"  # the unseen town family (sims.TOWN_FAMILIES)


def robot_environment(index: int) -> Environment:
    return RobotEnvironment(generate_robot_episode(TEST_SEED_OFFSET + index))


def driving_environment(index: int) -> Environment:
    # As studies.worlds.driving.DrivingStudy.test_scenario: the test towns alternate by route.
    return DrivingEnvironment(DrivingEpisode(DRIVING_TEST_TOWN, town_seed=index % 2, route_seed=index,
                                             route_length_m=DRIVING_ROUTE_LENGTH_M))


def parking_environment(index: int) -> Environment:
    return ParkingEnvironment(generate_parking_episode(TEST_SEED_OFFSET + index))


ENVIRONMENTS: dict[str, Callable[[int], Environment]] = {
    "robot": robot_environment,
    "driving": driving_environment,
    "parking": parking_environment,
}


def first_step(world: str, index: int = SCENARIO_INDEX) -> ProblemInstance:
    """The first planning step of unseen scenario ``index`` of ``world``: at the start, the
    previous control the environment starts from (at rest), time 0, no observation (a learned
    planner renders its own from the instance)."""
    env = ENVIRONMENTS[world](index)
    return env.instance(env.initial_state(), env.initial_control(), 0.0)


def instance_text(fields: dict[str, Any]) -> str:
    """The instance JSON with one field per line (values as ``json.dumps`` writes them: floats
    round-trip exactly)."""
    lines = [f"  {json.dumps(key)}: {json.dumps(value)}" for key, value in fields.items()]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def write_examples(out: Path) -> list[Path]:
    """Write one instance per world into ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for world in ENVIRONMENTS:
        fields = instance_to_json(first_step(world))
        text = instance_text(fields)
        parse_instance(json.loads(text))  # what the CLI reads back (raises InstanceError naming a field)
        path = out / f"{world}.json"
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python examples/make_examples.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write the instances into (default: examples/)")
    args = parser.parse_args(argv)
    for path in write_examples(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
