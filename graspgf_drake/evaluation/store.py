"""The per-episode results file: JSON lines, one episode per line, appended atomically.

Each record is written with a single ``write`` of one whole line on an ``O_APPEND`` descriptor and
fsync'ed before the next episode is counted as done. A run killed mid-write can leave at most one
torn last line; opening the file again cuts it off (that episode was not done and runs again). A
key that appears twice (it cannot, through this class) counts once: the first record wins. So a
killed evaluation, rerun with the same command, continues where it stopped and never repeats or
loses an episode.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from graspgf_drake.evaluation.plan import EpisodeKey


class ResultsError(ValueError):
    """A results file that cannot be used (the message names it)."""


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None  # JSON has no NaN; read back as None
    if hasattr(v, "item"):  # numpy scalars
        return _clean(v.item())
    return v


class ResultStore:
    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.records: dict[str, dict] = {}
        self.torn_bytes = 0
        self._load()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):  # a torn last line of a killed run: not an episode
            self.torn_bytes = len(data) - end
            with open(self.path, "r+b") as f:
                f.truncate(end)
                f.flush()
                os.fsync(f.fileno())
        for n, line in enumerate(data[:end].splitlines(), 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
                key = EpisodeKey.from_record(r).id
            except (ValueError, KeyError, TypeError) as e:
                raise ResultsError(f"{self.path}: line {n} is not an episode record ({e})") from None
            self.records.setdefault(key, r)

    def __contains__(self, key: EpisodeKey) -> bool:
        return key.id in self.records

    def __len__(self) -> int:
        return len(self.records)

    def append(self, record: dict) -> None:
        key = EpisodeKey.from_record(record).id
        if key in self.records:
            return
        line = (json.dumps({k: _clean(v) for k, v in record.items()}, sort_keys=True) + "\n").encode()
        written = os.write(self._fd, line)
        if written != len(line):  # a short write on a full disk: cut it off again, keep the file whole
            os.ftruncate(self._fd, os.lseek(self._fd, 0, os.SEEK_END) - written)
            raise OSError(f"{self.path}: short write ({written} of {len(line)} bytes)")
        os.fsync(self._fd)
        self.records[key] = record

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def move_policy_records(path: Path | str, policy: str, aside: Path | str,
                        checkpoint_sha256: str | None = None) -> int:
    """Move every record of ``policy`` (all its methods: ``:nocoll``, noise levels) from the results
    file ``path`` to ``aside`` (appended there first, then ``path`` rewritten atomically without them),
    so a retrained checkpoint's episodes can replace the old ones and nothing is lost. Returns how many
    moved. Not for a file another evaluation is appending to.

    ``checkpoint_sha256``: the checkpoint the moved records were made with (the run's fingerprint). A
    moved record that does not name one yet (written before records carried it) gets it, so the
    generations piled up in ``aside`` stay apart (``compare --a-checkpoint``)."""
    from graspgf_drake.atomic_file import atomic_write
    path, aside = Path(path), Path(aside)
    if not path.is_file():
        return 0
    keep, move = [], []
    for line in path.read_bytes().splitlines(keepends=True):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
        except ValueError:
            keep.append(line)  # a torn tail stays for ResultStore to cut off
            continue
        if r.get("policy") != policy:
            keep.append(line)
        elif checkpoint_sha256 is not None and "checkpoint_sha256" not in r:
            r["checkpoint_sha256"] = checkpoint_sha256
            move.append((json.dumps(r, sort_keys=True) + "\n").encode())
        else:
            move.append(line)
    if move:
        with open(aside, "ab") as f:
            f.write(b"".join(move))
            f.flush()
            os.fsync(f.fileno())
        with atomic_write(path) as f:
            f.write(b"".join(keep))
    return len(move)


def load_records(path: Path | str) -> list[dict]:
    """The episode records of a results file (read-only: a torn last line, the tail of a running or
    killed evaluation, is ignored, not cut off). Any other line that is not an episode record is an
    error naming it, as :class:`ResultStore` makes it. An episode repeated with another checkpoint
    (``checkpoint_sha256``: the generations ``--replace`` piles up in ``episodes.replaced.jsonl``) is
    kept once per checkpoint; the same episode twice with the same one (or none) counts once."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{path}: no such results file")
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1  # what follows the last newline is a torn (or empty) tail
    out: dict[str, dict] = {}
    for n, line in enumerate(data[:end].splitlines(), 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            key = EpisodeKey.from_record(r).id
        except (ValueError, KeyError, TypeError) as e:
            raise ResultsError(f"{path}: line {n} is not an episode record ({e})") from None
        out.setdefault((key, r.get("checkpoint_sha256")), r)
    return list(out.values())
