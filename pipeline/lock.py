"""One run per dataset: the driver of a run holds ``.state/lock`` on its dataset folder.

The lock file says who holds it (host, pid, start time). It is made with ``O_EXCL``, so two runs
starting together cannot both take it; it is removed when the run ends, however it ends short of a
SIGKILL, and a lock whose holder is gone (the same host, a pid no longer running) is taken over.
A holder on another host cannot be checked from here, so that lock stands until it is released
or removed by hand; the message says so. Ray workers never take it: only ``run_pipeline``, in
the driver, does. Taking it again in the process that holds it (a stage that runs the pipeline
on the same folder) is allowed.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from pathlib import Path

from schemas.layout import Dataset

_HELD: dict[Path, int] = {}
"""Lock files this process holds, with how many times it took each."""


class DatasetLocked(RuntimeError):
    """Another run holds the dataset's lock."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    return True


def _holder(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}  # being written, or damaged: treated as held by an unknown run


def _describe(holder: dict) -> str:
    started = holder.get("started")
    since = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(started)) if started else ""
    return f"host {holder.get('host', '?')}, pid {holder.get('pid', '?')}{since}"


def acquire(root: Path) -> Path:
    """Take the dataset's lock (see the module docstring); DatasetLocked names the holder."""
    path = Dataset(root).lock_path.resolve()
    if path in _HELD:
        _HELD[path] += 1
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    me = {"host": socket.gethostname(), "pid": os.getpid(), "started": time.time()}
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _holder(path)
            if holder is None:
                continue  # released meanwhile
            same_host = holder.get("host") == me["host"]
            if same_host and isinstance(holder.get("pid"), int) and not _alive(holder["pid"]):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()  # its holder is gone: take it over
                continue
            where = "" if same_host else "; a run on another host cannot be checked from here"
            raise DatasetLocked(f"{root}: another run is working on this dataset ({_describe(holder)}); "
                                f"wait for it to end, or remove {path} if it is gone{where}") from None
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
        _HELD[path] = 1
        return path
    raise DatasetLocked(f"{root}: could not take {path} (other runs keep taking it)")


def release(path: Path) -> None:
    _HELD[path] -= 1
    if _HELD[path] == 0:
        del _HELD[path]
        holder = _holder(path)
        if holder and holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
            path.unlink(missing_ok=True)


@contextlib.contextmanager
def dataset_lock(root: Path):
    """Hold the dataset's lock for the block."""
    path = acquire(Path(root))
    try:
        yield path
    finally:
        release(path)
