"""Atomic file writes: a temporary file in the target's folder, fsync, then rename over the target.

A process killed at any moment leaves either the old file or the complete new one, never a torn
one (data sets, checkpoints and progress files all rely on this for resumable long runs). Also the
one file digest (:func:`sha256`) by which run records, manifests and episode records name a file.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO


def sha256(path: str | Path) -> str:
    """A file's sha256 (read in 1 MiB blocks): what run.json and each episode record name a checkpoint by."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextmanager
def atomic_write(path: str | Path, suffix: str = ".tmp") -> Iterator[BinaryIO]:
    """``with atomic_write(p) as f: f.write(...)``; ``p`` appears only once the block succeeded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_write(path) as f:
        f.write(text.encode())


class LockedError(RuntimeError):
    """Another process holds the lock on this output."""


@contextmanager
def exclusive_lock(path: str | Path) -> Iterator[Path]:
    """Hold an exclusive lock on ``<path>.lock`` for the block, or raise LockedError at once.

    The lock is ``flock`` on the lock file: the kernel releases it when the holder exits or is
    killed, so a killed run leaves no stale lock (the empty lock file itself may stay).
    """
    import fcntl

    path = Path(path)
    lock = path.with_name(path.name + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise LockedError(f"{path}: another run is writing this output (lock {lock} is held)") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield lock
    finally:
        os.close(fd)


def stale_temporaries(path: str | Path) -> list[Path]:
    """Temporary files that :func:`atomic_write` of ``path`` (or of ``<path>.<anything>``) left behind
    when its process was killed: ``<name>.<random>.tmp[...]`` in the target's folder. Only remove them
    while holding :func:`exclusive_lock` on ``path`` (a running writer's temporary looks the same)."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    return sorted(p for p in path.parent.glob(glob_escape(path.name) + ".*.tmp*") if p.is_file())


def glob_escape(name: str) -> str:
    import glob
    return glob.escape(name)
