"""Atomic file writes: a temporary file in the target's folder, renamed into place once complete,
so a partial file never carries the final name (results, caches, reports, plans); and the content
digest the caches verify their entries by."""

from __future__ import annotations

import contextlib
import hashlib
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


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's content, read in 16 MiB blocks (a cache file may be larger than the
    memory to spare); what the caches store beside their entries to detect a changed byte."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(16 * 2**20), b""):
            digest.update(block)
    return digest.hexdigest()


@contextlib.contextmanager
def file_lock(path: str | Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``path`` (created if missing) for the block: two
    processes that build the same cache entry take it in turn, so the entry is made once and the
    second finds it finished. POSIX ``flock``; where ``fcntl`` is missing (Windows) the block runs
    unlocked, and the atomic writes alone keep every reader from a partial file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
