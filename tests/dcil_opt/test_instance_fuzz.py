"""Hostile arguments to the world constructors, ``ProblemInstance`` and the instance parser.

A world's fields, a ProblemInstance's blocks and an instance document get values of every JSON
type (tests/hostile.py) and numbers of every kind; each case ends in a ``ValueError`` naming
``Class.field`` (or an ``InstanceError`` naming the instance field), or in a valid object.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcil_opt import DrivingWorld, InstanceError, ProblemInstance, RobotWorld, instance_to_json, parse_instance

from ..hostile import ANY_JSON, DRIVING, NUMBERS, ROBOT, mutated_instances

CASES = settings(max_examples=150, derandomize=True, deadline=None)
WORLDS = {"robot": RobotWorld, "driving": DrivingWorld}


def field_values(world_cls: type) -> st.SearchStrategy:
    """Some of the class's fields, each set to any JSON value, a hostile number or a pair of them."""
    names = [f.name for f in dataclasses.fields(world_cls)]
    value = st.one_of(ANY_JSON, NUMBERS, st.tuples(NUMBERS, NUMBERS), st.tuples(NUMBERS), st.integers(-3, 30))
    return st.dictionaries(st.sampled_from(names), value, min_size=1, max_size=3)


@CASES
@given(world=st.sampled_from(sorted(WORLDS)), data=st.data())
def test_world_constructors_refuse_bad_fields_by_name(world, data):
    world_cls = WORLDS[world]
    fields = data.draw(field_values(world_cls))
    try:
        made = world_cls(**fields)
    except ValueError as error:
        message = str(error)
        assert len(message.splitlines()) == 1
        assert any(f"{world_cls.__name__}.{name}" in message or "KinematicBicycle" in message for name in fields), message
        return
    hash(made)  # a valid structure is hashable: its NLP is cached by it
    assert made.horizon >= 1 and made.dt > 0


@CASES
@given(world=st.sampled_from(sorted(WORLDS)), block_index=st.integers(0, 20),
       value=st.one_of(ANY_JSON, NUMBERS, st.lists(NUMBERS, max_size=5)), action=st.sampled_from(
           ["replace", "replace", "drop", "add", "world", "parameters"]))
def test_problem_instances_refuse_bad_blocks_by_name(world, block_index, value, action):
    base = parse_instance(ROBOT if world == "robot" else DRIVING)
    parameters = dict(base.parameters)
    name = sorted(parameters)[block_index % len(parameters)]
    arguments = {"world": base.world, "parameters": parameters}
    if action == "replace":
        parameters[name] = value
    elif action == "drop":
        del parameters[name]
    elif action == "add":
        parameters["unknown_block"] = value
    else:
        arguments[action] = value
    try:
        instance = ProblemInstance(**arguments)
    except ValueError as error:
        assert str(error).startswith("ProblemInstance.") and len(str(error).splitlines()) == 1
        return
    assert np.all(np.isfinite(instance.parameter_vector))
    assert action == "replace"  # only a value of the right shape and finite passes


@settings(max_examples=300, derandomize=True, deadline=None)
@given(data=st.one_of(mutated_instances(ROBOT), mutated_instances(DRIVING)))
def test_instance_documents_parse_or_name_the_field_and_round_trip(data):
    try:
        instance = parse_instance(data)
    except InstanceError as error:
        assert error.field and len(str(error).splitlines()) == 1
        return
    again = parse_instance(instance_to_json(instance))
    assert again.world == instance.world
    np.testing.assert_array_equal(again.parameter_vector, instance.parameter_vector)


@pytest.mark.parametrize("world", sorted(WORLDS))
def test_instance_constructors_refuse_non_finite_values(world):
    """The Python constructors (no JSON in between) check as the parser does."""
    if world == "robot":
        with pytest.raises(ValueError, match="initial_state"):
            RobotWorld().instance([0.0, np.nan, 0.0], [1.0, 1.0])
        with pytest.raises(ValueError, match="goal"):
            RobotWorld().instance([0.0, 0.0, 0.0], [np.inf, 1.0])
    else:
        lane = np.array([[0.0, 2.0], [50.0, 2.0]])
        with pytest.raises(ValueError, match="v_max"):
            DrivingWorld().instance([0.0, 0.0, 0.0, 5.0], lane, lane - [0.0, 4.0], v_max=np.nan)
