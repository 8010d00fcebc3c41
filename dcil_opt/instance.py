"""Instance JSON (docs/design.md §10) to :class:`~dcil_opt.types.ProblemInstance` and back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from .limits import MAX_INSTANCE_BYTES
from .types import ProblemInstance
from .validation import InstanceError
from .worlds import WORLDS


def parse_instance(data: Any) -> ProblemInstance:
    """Validate a decoded instance object; raises :class:`InstanceError` naming the field."""
    if not isinstance(data, Mapping):
        raise InstanceError("<instance>", f"must be a JSON object, got {type(data).__name__}")
    world = data.get("world")
    if not isinstance(world, str) or world not in WORLDS:
        shown = repr(world) if isinstance(world, (str, type(None))) else f"a JSON {type(world).__name__}"
        raise InstanceError("world", f"unknown world {shown[:60]}; expected one of {sorted(WORLDS)}")
    return WORLDS[world].instance_from_fields(data)


def load_instance(path: str | Path) -> ProblemInstance:
    """Read and validate an instance file (at most :data:`~dcil_opt.limits.MAX_INSTANCE_BYTES`)."""
    try:
        with open(path, "rb") as stream:
            raw = stream.read(MAX_INSTANCE_BYTES + 1)  # a larger file is never read whole
    except OSError as error:
        raise InstanceError("--instance", f"cannot read {str(path)!r}: {error.strerror}") from None
    except ValueError:  # a path the operating system cannot take (a null byte in it)
        raise InstanceError("--instance", f"cannot read {str(path)!r}: not a valid path") from None
    if len(raw) > MAX_INSTANCE_BYTES:
        raise InstanceError("--instance", f"{str(path)!r} is larger than {MAX_INSTANCE_BYTES // 2**20} MiB "
                                          "(size limits: docs/design.md §9)")
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as error:
        raise InstanceError("<json>", f"not UTF-8 text (byte {error.start})") from None
    except json.JSONDecodeError as error:
        raise InstanceError("<json>", f"malformed JSON at line {error.lineno} column {error.colno}: {error.msg}") from None
    except RecursionError:
        raise InstanceError("<json>", "nested too deeply") from None
    except ValueError as error:  # e.g. an integer literal of more than 4300 digits
        raise InstanceError("<json>", f"unreadable value: {str(error)[:80]}") from None
    return parse_instance(data)


def instance_to_json(instance: ProblemInstance) -> dict[str, Any]:
    """The JSON fields of an instance (round-trips through :func:`parse_instance`)."""
    return instance.world.instance_fields(instance)
