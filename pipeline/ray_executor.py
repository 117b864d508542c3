"""The Ray executor: all of the project's Ray code lives here.

Joins a cluster at ``address`` or starts a local one. The project's code travels with the job
(Ray's ``runtime_env`` working_dir: the repository without its data runs, venv and git folder),
so worker nodes need only the pinned Python packages (``make setup``), not a copy of the
project. The dataset root must be on storage every node sees (a shared filesystem), since
workers commit their outputs there.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable, Iterable, Iterator

from pipeline.registry import ConfigError

REPO = Path(__file__).resolve().parent.parent
SHIPPED_EXCLUDES = [".git", ".venv", "data/runs", "**/__pycache__", "*.egg-info", ".pytest_cache"]


def runtime_env() -> dict:
    """What a job ships to every worker: the repository's code and small assets."""
    return {"working_dir": str(REPO), "excludes": SHIPPED_EXCLUDES}


class RayExecutor:
    def __init__(self, workers: int = 0, address: str | None = None):
        import ray

        self._ray = ray
        self._started_here = not ray.is_initialized()
        if self._started_here:
            kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False,
                          runtime_env=runtime_env())
            if address:
                ray.init(address=address, **kwargs)
            else:
                # "local" starts a cluster of our own even where another one runs on this machine
                # (a bare init would join that one, whose resources are not ours to set).
                ray.init(address="local", num_cpus=workers or None, **kwargs)
        self._remote_cache: dict[Callable, object] = {}
        self._lock = threading.Lock()  # stages side by side map from their own threads

    def options(self, spec) -> dict:
        """Ray's resource request for a task: its stage's threads as CPUs, a GPU where it uses one
        and the cluster has any (with device cuda and no GPU in the cluster, an error)."""
        gpus = self._ray.cluster_resources().get("GPU", 0)
        if spec.gpus and spec.device == "cuda" and not gpus:
            raise ConfigError(f"device is cuda but the Ray cluster has no GPU (stage {spec.stage})")
        return {"num_cpus": max(1, spec.threads), "num_gpus": 1 if spec.gpus and gpus else 0}

    def map(self, fn: Callable, specs: Iterable) -> Iterator:
        ray = self._ray
        with self._lock:
            if fn not in self._remote_cache:
                self._remote_cache[fn] = ray.remote(fn)
            remote = self._remote_cache[fn]
        pending = [remote.options(**self.options(s)).remote(s) for s in specs]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])  # re-raises a task's error here
        finally:
            for ref in pending:
                ray.cancel(ref)

    def release_workers(self) -> None:
        """Nothing to do: Ray keeps and reaps its own worker pool, which may serve other
        drivers, so the runner does not stop its workers between stages."""

    def close(self) -> None:
        if self._started_here:
            self._ray.shutdown()
