"""What a task or a stage costs: wall time, CPU time and peak resident memory.

A task measures itself (CPU time of its process, its peak RSS sampled on a thread), so the
figures hold under every executor; the runner also samples the driver and its worker processes
together while a stage runs, since tasks side by side add up.
"""
from __future__ import annotations

import threading
import time

import psutil

SAMPLE_S = 0.2
"""Seconds between RSS samples. A tree sample lists every process (psutil scans /proc), so it is
not free; a peak shorter than this can be missed, which stages that hold memory for seconds do not."""


class _Sampler:
    """Peak of ``measure()`` (bytes), sampled on a daemon thread until ``stop``."""

    def __init__(self, measure):
        self._measure = measure
        self.peak = measure()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="rss-sampler")
        self._thread.start()

    def _run(self) -> None:
        while not self._done.wait(SAMPLE_S):
            try:
                self.peak = max(self.peak, self._measure())
            except psutil.Error:  # a worker exited between listing and reading it
                continue

    def stop(self) -> int:
        self._done.set()
        self._thread.join()
        return self.peak


class Meter:
    """Wall and CPU seconds and peak RSS (MiB) between ``start`` and ``stop``: of this process,
    or (``tree``) of this process and its children together."""

    def __init__(self, tree: bool = False):
        self.tree = tree
        self._proc = psutil.Process()

    def _rss(self) -> int:
        procs = [self._proc] + (self._proc.children(recursive=True) if self.tree else [])
        total = 0
        for p in procs:
            try:
                total += p.memory_info().rss
            except psutil.Error:
                continue
        return total

    def start(self) -> "Meter":
        self._wall = time.perf_counter()
        self._cpu = time.process_time()
        self._sampler = _Sampler(self._rss)
        return self

    def stop(self) -> dict[str, float]:
        peak = self._sampler.stop()
        return {"wall_s": round(time.perf_counter() - self._wall, 3),
                "cpu_s": round(time.process_time() - self._cpu, 3),
                "peak_rss_mb": round(peak / 2**20, 1)}
