"""The Ray executor: all of the project's Ray code lives here.

Joins a cluster at ``address`` or starts a local one. The dataset root must be on storage every
node sees (a shared filesystem), since workers commit their outputs there.
"""
from __future__ import annotations

import os
import sys
from dataclasses import replace
from typing import Callable, Iterable, Iterator


class RayExecutor:
    def __init__(self, workers: int = 0, address: str | None = None):
        import ray

        self._ray = ray
        self._started_here = not ray.is_initialized()
        if self._started_here:
            kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
            if address:
                ray.init(address=address, **kwargs)
            else:
                # Workers of a local cluster import the same code as this driver.
                path = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
                ray.init(num_cpus=workers or None, runtime_env={"env_vars": {"PYTHONPATH": path}}, **kwargs)
        self._remote_cache: dict[Callable, object] = {}

    def map(self, fn: Callable, specs: Iterable) -> Iterator:
        ray = self._ray
        if fn not in self._remote_cache:
            self._remote_cache[fn] = ray.remote(num_cpus=1)(fn)
        remote = self._remote_cache[fn]
        pending = [remote.remote(replace(s, threads=1)) for s in specs]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])  # re-raises a task's error here
        finally:
            for ref in pending:
                ray.cancel(ref)

    def close(self) -> None:
        if self._started_here:
            self._ray.shutdown()
