"""The local executor: a process pool over tasks (the Ray one is in ray_executor.py)."""
from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections import deque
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


class _Gate:
    """The cores and GPUs that tasks in flight hold, across every stage running at once: a task
    takes its stage's threads in cores (at most all of them) and a GPU if it uses one."""

    def __init__(self, cores: int, gpus: int):
        self.cap = {"cores": cores, "gpus": gpus}
        self._free = dict(self.cap)
        self._cond = threading.Condition()

    def need(self, spec) -> dict[str, int]:
        return {"cores": min(self.cap["cores"], max(1, spec.threads)),
                "gpus": 1 if spec.gpus and self.cap["gpus"] else 0}

    def acquire(self, need: dict[str, int], block: bool) -> bool:
        with self._cond:
            fits = lambda: all(self._free[k] >= v for k, v in need.items())  # noqa: E731
            if not (self._cond.wait_for(fits) if block else fits()):
                return False
            for k, v in need.items():
                self._free[k] -= v
            return True

    def release(self, need: dict[str, int]) -> None:
        with self._cond:
            for k, v in need.items():
                self._free[k] += v
            self._cond.notify_all()


class LocalExecutor:
    """Runs tasks in worker processes; one worker means in this process (easy to debug).

    Tasks run at once as far as the cores allow (``workers`` of them, each task taking its
    stage's threads) and one at a time per GPU (each would load its own model); several stages
    may feed it at once, from their own threads."""

    def __init__(self, workers: int = 0):
        self.workers = workers or default_workers()
        self._pool: ProcessPoolExecutor | None = None
        self._gate: _Gate | None = None
        self._lock = threading.Lock()

    def _start(self) -> tuple[ProcessPoolExecutor, _Gate]:
        with self._lock:
            if self._pool is None:
                # spawn: torch and open3d keep threads that do not survive fork.
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_exit_with_parent, initargs=(os.getpid(),))
                self._gate = _Gate(min(self.workers, default_workers()), gpu_count())
            return self._pool, self._gate

    def map(self, fn: Callable, specs: Iterable) -> Iterator:
        queue = deque(specs)
        if self.workers <= 1:
            yield from map(fn, queue)
            return
        pool, gate = self._start()
        pending: set = set()
        try:
            while queue or pending:
                # Submit while the gate has room; wait for room only with nothing of ours in flight.
                while queue:
                    need = gate.need(queue[0])
                    if not gate.acquire(need, block=not pending):
                        break
                    fut = pool.submit(fn, queue.popleft())
                    fut.add_done_callback(lambda _, need=need: gate.release(need))
                    pending.add(fut)
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()  # re-raises a task's error here
        finally:
            for fut in pending:
                fut.cancel()

    def release_workers(self) -> None:
        """Stop the worker processes between stages. A worker keeps the memory of its last
        tasks (a captioning worker about 1.8 GB); a stage that runs in the driver gets it back,
        and the next parallel stage starts fresh workers (a few seconds)."""
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
