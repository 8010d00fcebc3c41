"""Instance JSON (docs/design.md §10) to :class:`~dcil_opt.types.ProblemInstance` and back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from .types import ProblemInstance
from .validation import InstanceError
from .worlds import WORLDS


def parse_instance(data: Any) -> ProblemInstance:
    """Validate a decoded instance object; raises :class:`InstanceError` naming the field."""
    if not isinstance(data, Mapping):
        raise InstanceError("<instance>", f"must be a JSON object, got {type(data).__name__}")
    world = data.get("world")
    if world not in WORLDS:
        raise InstanceError("world", f"unknown world {world!r}; expected one of {sorted(WORLDS)}")
    return WORLDS[world].instance_from_fields(data)


def load_instance(path: str | Path) -> ProblemInstance:
    """Read and validate an instance file."""
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise InstanceError("--instance", f"cannot read {str(path)!r}: {error.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise InstanceError("<json>", f"malformed JSON at line {error.lineno} column {error.colno}: {error.msg}") from None
    return parse_instance(data)


def instance_to_json(instance: ProblemInstance) -> dict[str, Any]:
    """The JSON fields of an instance (round-trips through :func:`parse_instance`)."""
    return instance.world.instance_fields(instance)
