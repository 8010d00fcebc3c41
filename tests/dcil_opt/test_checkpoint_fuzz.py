"""Damaged, tampered and malicious checkpoints (dcil_opt.checkpoints).

A checkpoint of a smoke DCIL model is truncated, has bytes overwritten, is loaded for another
world, carries another format, has any entry of its payload replaced (any JSON value, tensors of
other shapes, types or non-finite values), or is crafted to run code when unpickled. Each case
ends in a ``ValueError`` naming the file, or in a policy whose planner returns a plan with a
status; no case runs code.
"""

from __future__ import annotations

import io
import os
import pickle
from datetime import timedelta
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcil_opt import DrivingWorld, RobotWorld
from dcil_opt.checkpoints import CHECKPOINT_FORMAT, load_checkpoint, save_checkpoint
from solvers import make_planner

from ..hostile import ANY_JSON, STATUSES
from ..learned_fixtures import trained

CASES = settings(max_examples=120, deadline=timedelta(seconds=30), derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
TENSORS = st.sampled_from([torch.zeros(0), torch.full((3,), float("nan")), torch.zeros(2, 2, dtype=torch.int64),
                           torch.ones(10**3), torch.tensor(1e38), torch.zeros(1, 1, 1, 1)])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> tuple[bytes, dict]:
    """The bytes of a smoke DCIL checkpoint and its payload."""
    policy, log = trained("robot", "dcil")
    path = tmp_path_factory.mktemp("checkpoint") / "dcil.pt"
    save_checkpoint(path, policy, RobotWorld(), log)
    return path.read_bytes(), torch.load(path, weights_only=True)


def plans_or_refuses(path: Path) -> None:
    """Load ``path``: a ValueError naming it, or a policy that plans with a status."""
    try:
        policy, _, _ = load_checkpoint(path)
    except ValueError as error:
        assert str(path) in str(error) and len(str(error).splitlines()) == 1
        return
    plan = make_planner("dcil", policy=policy).plan(
        RobotWorld().instance([0.0, 0.0, 0.0], [8.0, 0.0], [[3.0, 0.5, 1.0]]))
    assert plan.status.value in STATUSES


@CASES
@given(cut=st.floats(0, 1, exclude_max=True))
def test_truncated_checkpoints_are_refused(checkpoint, cut, tmp_path):
    data, _ = checkpoint
    path = tmp_path / "cut.pt"
    path.write_bytes(data[:int(cut * len(data))])
    with pytest.raises(ValueError, match="cut.pt"):
        load_checkpoint(path)


@CASES
@given(offsets=st.lists(st.floats(0, 1, exclude_max=True), min_size=1, max_size=4), byte=st.integers(0, 255))
def test_overwritten_bytes_are_refused_or_plan(checkpoint, offsets, byte, tmp_path):
    data = bytearray(checkpoint[0])
    for offset in offsets:
        data[int(offset * len(data))] = byte
    path = tmp_path / "damaged.pt"
    path.write_bytes(bytes(data))
    plans_or_refuses(path)


def _replace(payload, keys, value):
    """``payload`` (nested dicts and lists) with the entry at ``keys`` (cut to what exists) set to ``value``."""
    if not keys or not isinstance(payload, (dict, list)) or not payload:
        return value
    options = sorted(payload) if isinstance(payload, dict) else range(len(payload))
    key = list(options)[keys[0] % len(options)]
    copy = dict(payload) if isinstance(payload, dict) else list(payload)
    copy[key] = _replace(payload[key], keys[1:], value)
    return copy


@CASES
@given(keys=st.lists(st.integers(0, 40), min_size=1, max_size=4), value=st.one_of(ANY_JSON, TENSORS))
def test_tampered_payloads_are_refused_or_plan(checkpoint, keys, value, tmp_path):
    payload = _replace(checkpoint[1], keys, value)
    path = tmp_path / "tampered.pt"
    torch.save(payload, path)
    plans_or_refuses(path)


@pytest.mark.parametrize("fmt", [None, 2, CHECKPOINT_FORMAT + 1, "3", [3]])
def test_another_format_is_refused(checkpoint, fmt, tmp_path):
    path = tmp_path / "format.pt"
    torch.save({**checkpoint[1], "format": fmt}, path)
    with pytest.raises(ValueError, match="not a dcil-opt checkpoint"):
        load_checkpoint(path)


def test_a_checkpoint_of_another_world_is_refused(checkpoint, tmp_path):
    path = tmp_path / "robot.pt"
    path.write_bytes(checkpoint[0])
    with pytest.raises(ValueError, match="was trained for"):
        load_checkpoint(path, DrivingWorld())
    payload = checkpoint[1]
    torch.save({**payload, "world": {**payload["world"], "name": "driving"}}, path)
    with pytest.raises(ValueError, match="damaged or from another version"):
        load_checkpoint(path)  # a driving structure with the robot's fields


class RunsCode:
    """Unpickling this calls ``os.mkdir(marker)``: what a crafted checkpoint would do with os.system."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return os.mkdir, (self.marker,)


@pytest.mark.parametrize("container", ["torch.save", "raw pickle", "inside a tensor dict"])
def test_a_checkpoint_crafted_to_run_code_is_refused_without_running_it(checkpoint, container, tmp_path):
    marker = tmp_path / "code-ran"
    path = tmp_path / "crafted.pt"
    if container == "raw pickle":
        path.write_bytes(pickle.dumps({"format": CHECKPOINT_FORMAT, "payload": RunsCode(str(marker))}))
    else:
        payload = {"format": CHECKPOINT_FORMAT, "world": RunsCode(str(marker))}
        if container == "inside a tensor dict":
            payload = {**checkpoint[1], "state_dict": {**checkpoint[1]["state_dict"], "extra": RunsCode(str(marker))}}
        buffer = io.BytesIO()
        torch.save(payload, buffer)
        path.write_bytes(buffer.getvalue())
    with pytest.raises(ValueError, match="cannot read checkpoint"):
        load_checkpoint(path)
    assert not marker.exists()
    try:  # the file really runs code when loaded without weights_only (what format 2 did)
        torch.load(path, weights_only=False)
    except Exception:  # noqa: BLE001 - the payload is no checkpoint; only the side effect matters
        pass
    assert marker.exists()
