"""Atomic file writes: a temporary file in the target's folder, fsync, then rename over the target.

A process killed at any moment leaves either the old file or the complete new one, never a torn
one (data sets, checkpoints and progress files all rely on this for resumable long runs).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO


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
