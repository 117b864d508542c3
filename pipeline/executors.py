"""The local executor: a process pool over tasks (the Ray one is in ray_executor.py)."""
from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable, Iterable, Iterator


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def gpu_count() -> int:
    import torch

    return torch.cuda.device_count()


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: when the run is killed, its workers go too (each holds hundreds of MB,
    and a worker left behind would hold them until it is found and killed by hand)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)  # the parent is gone: the task's staging folder is wiped when it reruns

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


class LocalExecutor:
    """Runs tasks in worker processes; one worker means in this process (easy to debug).

    At most ``workers`` tasks run at once, fewer when a stage's tasks declare more threads each
    (cores / threads) or need the GPU (one at a time per GPU: each would load its own model)."""

    def __init__(self, workers: int = 0):
        self.workers = workers or default_workers()
        self._pool: ProcessPoolExecutor | None = None

    def concurrency(self, spec) -> int:
        cap = min(self.workers, max(1, default_workers() // max(1, spec.threads)))
        if spec.gpus and gpu_count():
            cap = min(cap, gpu_count())
        return cap

    def map(self, fn: Callable, specs: Iterable) -> Iterator:
        specs = list(specs)
        if not specs:
            return
        cap = self.concurrency(specs[0])
        if cap <= 1 or self.workers <= 1:
            yield from map(fn, specs)
            return
        if self._pool is None:
            # spawn: torch and open3d keep threads that do not survive fork.
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_exit_with_parent, initargs=(os.getpid(),))
        queue = iter(specs)
        pending = {self._pool.submit(fn, s) for _, s in zip(range(cap), queue)}  # range first: zip pulls from it first
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()  # re-raises a task's error here
                    nxt = next(queue, None)
                    if nxt is not None:
                        pending.add(self._pool.submit(fn, nxt))
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
