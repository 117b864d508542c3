"""Atomic file writes and content hashes."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

TMP_SUFFIX = ".envdream-tmp"


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write via a temporary name and rename, so a reader never sees half a file.

    ``durable`` flushes the data to disk before the rename, so that the file survives a power
    cut too. Without it the rename still keeps a killed writer from leaving half a file; it is
    for many small outputs that a rerun remakes in seconds (``envdream partition``: 90 fsyncs
    were a tenth of its time).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}{TMP_SUFFIX}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
    except OSError as exc:
        tmp.unlink(missing_ok=True)  # a failed write (a full disk) leaves no half file behind
        if exc.filename is None:
            exc.filename = str(path)
        raise
    os.replace(tmp, path)


def atomic_write_json(path: Path, obj: object) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=1, sort_keys=True).encode())


_DIGESTS: dict[tuple, str] = {}


def sha256_file(path: Path, cached: bool = True) -> str:
    """The file's SHA-256, remembered per process by its path and stat (``cached=False`` reads it
    again whatever its stat says: ``envdream status --verify``).

    The runner keys every task by the digests of its inputs, twice for a task it runs (its key
    and its scratch key), and many tasks share inputs: each of 270 dream tasks reads the
    dreamer's checkpoint and the panoramas of two of the 61 train houses. The pipeline replaces
    files whole (a new inode, ``atomic_write_bytes``); a file edited in place gets a new size or
    modification time, either of which is a new key.
    """
    st = os.stat(path)
    key = (os.fspath(path), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key not in _DIGESTS or not cached:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def sweep_temporaries(root: Path) -> int:
    """Remove temporary files a killed run left behind; returns how many."""
    n = 0
    for tmp in root.rglob(f"*{TMP_SUFFIX}"):
        tmp.unlink(missing_ok=True)
        n += 1
    return n
