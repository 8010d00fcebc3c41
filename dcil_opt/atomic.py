"""Atomic file writes: a temporary file in the target's folder, renamed into place once complete,
so a partial file never carries the final name (results, caches, reports, plans)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[str]:
    """A temporary path to write ``target`` through; renamed to ``target`` when the block ends
    without an error, removed otherwise."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(handle)
    try:
        yield temporary
        os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def write_atomic(target: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text or bytes) to ``target`` atomically; returns the target."""
    with atomic_path(target) as temporary:
        with open(temporary, "wb" if isinstance(data, bytes) else "w") as stream:
            stream.write(data)
    return Path(target)
