"""The stage runner: shards by task, commits outputs atomically, skips what is done.

State lives under ``<root>/.state``:
  staging/<stage>/<task>/   outputs of a running task, moved into place when it succeeds
  scratch/<stage>/<task>/<key>/  what a task keeps across a kill (resume checkpoints); this key
                                 leaves out the stage's ``resume_across`` fields
  done/<stage>/<task>.json  completion marker: input key, output hashes, stats
  logs/<stage>/<task>.log   per-task log
  lock                      the run that holds the dataset (pipeline/lock.py)
A task is redone when its marker is missing, its key (stage fingerprint + input hashes)
changed, or one of its outputs is gone or no longer has the hash the marker recorded.
"""
from __future__ import annotations

import errno
import hashlib
import json
import logging
import os
import shutil
import threading
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field, replace
from pathlib import Path

from pydantic import BaseModel

from pipeline import progress
from pipeline.config import RunOptions, config_from_dict, resolve_device
from pipeline.files import atomic_write_json, sha256_file, sweep_temporaries
from pipeline.lock import dataset_lock
from pipeline.metering import Meter
from pipeline.registry import ENTRIES, StageEntry, entry
from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.layout import Dataset

FINISH = "_finish"


def state_dir(root: Path) -> Path:
    return Dataset(root).state_dir


def marker_path(root: Path, stage: str, task: str) -> Path:
    return state_dir(root) / "done" / stage / f"{task}.json"


def task_seed(seed: int, stage: str, task: str) -> int:
    digest = hashlib.sha256(f"{seed}/{stage}/{task}".encode()).hexdigest()
    return int(digest[:8], 16)


def task_key(stage: Stage, root: Path, task: str, resuming: bool = False) -> str:
    """The fingerprint of a task's config and inputs; with ``resuming``, the key of its scratch
    folder, which leaves out the fields a run may resume across."""
    h = hashlib.sha256(stage.task_fingerprint(task, stage.resume_across if resuming else frozenset()).encode())
    for path in sorted(stage.inputs(root, task)):
        rel = os.path.relpath(path, root)
        digest = sha256_file(path) if Path(path).is_file() else "missing"
        h.update(f"{rel}={digest};".encode())
    return h.hexdigest()


def read_marker(root: Path, stage: str, task: str) -> dict | None:
    path = marker_path(root, stage, task)
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_done(root: Path, stage: str, task: str, key: str) -> bool:
    """Whether the task's marker has this key and its outputs still have the hashes it recorded
    (a truncated or damaged output makes the task run again)."""
    marker = read_marker(root, stage, task)
    if marker is None or marker.get("key") != key:
        return False
    return not damaged(root, marker)


def damaged(root: Path, marker: dict, cached: bool = True) -> dict[str, str]:
    """The outputs of a marker that are ``missing`` or ``changed`` since it was written."""
    out = {}
    for rel, digest in marker["outputs"].items():
        path = root / rel
        if not path.is_file():
            out[rel] = "missing"
        elif sha256_file(path, cached) != digest:
            out[rel] = "changed"
    return out


def verify(root: Path) -> list[tuple[str, str, str, str]]:
    """(stage, task, output, missing | changed) for every finished task's outputs, each file
    hashed afresh against its marker: ``envdream status --verify``."""
    rows = []
    for path in sorted((state_dir(root) / "done").glob("*/*.json")):
        marker = read_marker(root, path.parent.name, path.stem)
        if marker is None:
            continue
        rows += [(path.parent.name, path.stem, rel, why) for rel, why in sorted(damaged(root, marker, False).items())]
    return rows


@dataclass
class TaskSpec:
    """Everything a worker needs to run one task; plain data so it pickles anywhere."""

    stage: str
    task: str
    key: str
    root: str
    config: dict
    device: str
    """The config's device (auto, cpu, cuda), resolved in the worker: on a cluster, the node
    that runs the task is the one whose GPU counts. A stage that uses no GPU gets cpu."""
    entries: tuple = ()
    """The stage entries (plain 4-tuples) that make up the config model, this stage's among them."""
    scratch_key: str = ""
    """Names the scratch folder (``key`` when empty)."""
    threads: int = 0
    """CPU threads the task may use (the stage's declaration; 0: all, in the main process)."""
    gpus: int = 0
    """GPUs the task asks for: 1 for a stage that uses one when the device allows it."""
    step_bars: bool = False
    """Draw bars over a task's own steps (only for tasks run in the main process)."""


@dataclass
class TaskResult:
    task: str
    seconds: float
    stats: dict = field(default_factory=dict)
    outputs: int = 0


class DiskFull(RuntimeError):
    """A task's write failed for lack of space (one line for the CLI; no marker was written)."""


def execute_task(spec: TaskSpec) -> TaskResult:
    """Run one task and commit its outputs; the same function under every executor."""
    try:
        if not spec.threads:
            return _execute(spec)
        import torch

        before = torch.get_num_threads()  # a task run in the main process must not leave it at one thread
        torch.set_num_threads(spec.threads)
        try:
            return _execute(spec)
        finally:
            torch.set_num_threads(before)
    except OSError as exc:
        # The failing write's own path when the OS names it (open, rename), else the task's
        # staging folder, where every output of the task is written first.
        where = Path(exc.filename) if exc.filename else state_dir(Path(spec.root)) / "staging" / spec.stage / spec.task
        if not out_of_space(exc, where):
            raise
        raise disk_full(where, f" while {spec.stage} {spec.task} wrote its outputs",
                        "the task is not marked done: ") from None


def disk_full(where: Path, doing: str = "", state: str = "") -> DiskFull:
    """The one-line error of a write at ``where`` that ran out of space (a task's, or the driver's)."""
    return DiskFull(f"{where}: no space left on device{doing} ({free_space(where)} free there); {state}"
                    "free some space and rerun the same command to resume")


def _free_bytes(path: Path) -> int | None:
    """Free bytes of the filesystem that holds ``path`` (its nearest existing folder)."""
    path = Path(path)
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None


def free_space(path: Path) -> str:
    free = _free_bytes(path)
    return "unknown" if free is None else f"{free / 2**20:.1f} MiB"


def out_of_space(exc: OSError, where: Path) -> bool:
    """Whether a failed write ran out of space: ENOSPC, or a write error without an errno (numpy's
    and HDF5's short writes say only how much was written) where the disk has under 1 MiB left."""
    if exc.errno == errno.ENOSPC:
        return True
    free = _free_bytes(where)
    return not exc.errno and free is not None and free < 2**20


def _execute(spec: TaskSpec) -> TaskResult:
    progress.set_step_bars(spec.step_bars)
    root = Path(spec.root)
    if not root.is_dir():  # a cluster node without the shared filesystem the dataset is on
        import socket

        raise DataError(root, spec.task, None, f"worker node {socket.gethostname()} cannot see the dataset folder "
                                               "(the dataset must be on storage every node mounts at the same path)")
    entries = tuple(StageEntry(*e) for e in spec.entries)
    config = config_from_dict(spec.config, entries)
    stage: Stage = entry(spec.stage, entries).stage_class()(config)
    staging = state_dir(root) / "staging" / spec.stage / spec.task
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    log_path = state_dir(root) / "logs" / spec.stage / f"{spec.task}.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    logger = logging.getLogger(f"envdream.{spec.stage}.{spec.task}")
    logger.setLevel(logging.INFO)
    handler = logging.FileHandler(log_path, mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    scratch_root = state_dir(root) / "scratch" / spec.stage / spec.task
    scratch = scratch_root / (spec.scratch_key or spec.key)[:16]
    for old in scratch_root.glob("*"):
        if old != scratch:  # left by a run with other inputs or config: never resume from it
            shutil.rmtree(old, ignore_errors=True)
    scratch.mkdir(parents=True, exist_ok=True)
    ctx = TaskContext(
        stage=spec.stage, task=spec.task, root=root, staging=staging,
        seed=task_seed(config.seed, spec.stage, spec.task), scratch=scratch, device=resolve_device(spec.device),
        threads=spec.threads, log=logger,
    )
    meter = Meter().start()
    try:
        stats = stage.finish(ctx) if spec.task == FINISH else stage.run(ctx)
        previous = (read_marker(root, spec.stage, spec.task) or {}).get("outputs", {})
        outputs = _commit(root, staging)
        for rel in set(previous) - set(outputs):  # what the task wrote last time and not now
            (root / rel).unlink(missing_ok=True)
        shutil.rmtree(scratch_root, ignore_errors=True)
    except BaseException:
        logger.error("task failed:\n%s", traceback.format_exc())
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        logger.removeHandler(handler)
        handler.close()
    cost = meter.stop()
    atomic_write_json(
        marker_path(root, spec.stage, spec.task),
        {"key": spec.key, "outputs": outputs, "stats": stats or {}, "cost": cost},
    )
    return TaskResult(spec.task, cost["wall_s"], dict(stats or {}), len(outputs))


def _commit(root: Path, staging: Path) -> dict[str, str]:
    """Move staged files into the dataset; returns {relative path: sha256}."""
    outputs: dict[str, str] = {}
    for path in sorted(p for p in staging.rglob("*") if p.is_file()):
        rel = path.relative_to(staging).as_posix()
        outputs[rel] = sha256_file(path)
        dest = root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(path, dest)
    shutil.rmtree(staging, ignore_errors=True)
    return outputs


@dataclass
class StageSummary:
    stage: str
    tasks: int
    ran: int
    seconds: float
    stats: dict
    cost: dict = field(default_factory=dict)
    """wall_s (this run), task_wall_s and task_cpu_s (over every task's marker: what the outputs
    cost to make, across resumed runs too), peak_rss_mb."""

    def line(self) -> str:
        rate = self.ran / self.seconds if self.seconds > 0 else 0.0
        extra = ", ".join(f"{k} {v:g}" for k, v in sorted(self.stats.items()) if isinstance(v, (int, float)))
        cost = f", peak {self.cost['peak_rss_mb']:.0f} MiB" if self.cost else ""
        return (f"{self.stage}: {self.tasks} tasks, {self.ran} run, {self.tasks - self.ran} up to date, "
                f"{self.seconds:.1f} s, {rate:.2f} tasks/s{cost}" + (f"; {extra}" if extra else ""))


def make_executor(options: RunOptions):
    if options.executor == "local":
        from pipeline.executors import LocalExecutor

        return LocalExecutor(options.workers)
    if options.executor == "ray":
        from pipeline.ray_executor import RayExecutor

        return RayExecutor(options.workers, options.ray_address)
    raise ValueError(f"unknown executor {options.executor!r} (local or ray)")


def run_pipeline(config: BaseModel, root: Path, stage_names: list[str], options: RunOptions,
                 entries: tuple[StageEntry, ...] = tuple(ENTRIES), echo=print) -> list[StageSummary]:
    """Run the named stages over the dataset at ``root``, as a graph of their ``needs``.

    A stage starts once the stages it needs (those of them in this run) have finished. Parallel
    stages that do not need each other run side by side, their tasks sharing the executor's
    cores and GPUs; a stage that runs in this process (``parallel = False``, with all its
    cores, or a lone task) runs alone. Stages start in the order given: none overtakes an earlier one
    that is ready but waiting for cores. Returns the summaries in that order."""
    root.mkdir(parents=True, exist_ok=True)
    with dataset_lock(root):  # one run per dataset (pipeline/lock.py)
        sweep_temporaries(root)
        shutil.rmtree(state_dir(root) / "staging", ignore_errors=True)
        stages = [entry(name, entries).stage_class()(config) for name in stage_names]
        executor = make_executor(options) if any(s.parallel for s in stages) else None
        try:
            summaries = _Scheduler(stages, config, root, executor, options, entries, echo).run()
        finally:
            if executor is not None:
                executor.close()
            shutil.rmtree(state_dir(root) / "staging", ignore_errors=True)
    return [summaries[s.name] for s in stages]


class _Scheduler:
    """Starts each stage on its own thread when its needs are met and the cores allow it."""

    def __init__(self, stages: list[Stage], config: BaseModel, root: Path, executor, options: RunOptions,
                 entries: tuple[StageEntry, ...], echo):
        self.stages, self.config, self.root, self.executor = stages, config, root, executor
        self.options, self.entries, self.echo = options, entries, echo
        names = {s.name for s in stages}
        self.needs = {s.name: set(s.needs) & names for s in stages}
        self.side_by_side = executor is not None and getattr(executor, "workers", 2) > 1
        self.lock = threading.Lock()  # the manifest and the echo
        self.abort = threading.Event()  # a stage failed: stop feeding tasks, start nothing new

    def run(self) -> dict[str, StageSummary]:
        pending = list(self.stages)
        running: dict[Future, tuple[Stage, bool]] = {}  # future -> (stage, runs alone)
        finished: dict[str, StageSummary] = {}
        error: BaseException | None = None
        with ThreadPoolExecutor(max_workers=max(1, len(self.stages)), thread_name_prefix="stage") as pool:
            while pending or running:
                if error is None:
                    try:  # finding a stage's tasks reads its inputs, and may find them bad
                        startable = self._startable(pending, running, finished)
                    except BaseException as exc:
                        error, startable = exc, []
                        self.abort.set()
                    for stage, alone, plan in startable:
                        pending.remove(stage)
                        running[pool.submit(self._stage, stage, plan, alone)] = (stage, alone)
                if not running:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    stage, _ = running.pop(fut)
                    try:
                        finished[stage.name] = fut.result()
                    except BaseException as exc:  # the first error wins; the others finish their task
                        if error is None:
                            error = exc
                        self.abort.set()
        if error is not None:
            raise error
        return finished

    def _startable(self, pending, running, finished):
        """The stages to start now, with whether each runs alone and its plan."""
        if any(alone for _, alone in running.values()):
            return []
        ready = []
        for stage in pending:
            if not self.needs[stage.name] <= set(finished):
                continue
            if not (stage.parallel and self.side_by_side):
                if running or ready:  # it needs the machine to itself: wait, and let none overtake it
                    break
                if not stage.parallel and self.executor is not None:
                    # Nothing else runs: the idle workers would only hold memory (before the
                    # plan, whose meter starts the stage's peak).
                    self.executor.release_workers()
                return [(stage, True, _plan(stage, self.config, self.root, self.entries))]
            ready.append(stage)
        plans = [(s, _plan(s, self.config, self.root, self.entries)) for s in ready]
        if len(plans) == 1 and not running and len(plans[0][1].todo) <= 1:
            return [(plans[0][0], True, plans[0][1])]  # a lone task: in this process (its step bar shows)
        return [(s, False, plan) for s, plan in plans]

    def _stage(self, stage: Stage, plan: "_Plan", alone: bool) -> StageSummary:
        # A lone parallel stage still hands its tasks to the executor; only a single task, or a
        # stage that is not parallel, runs in this process.
        inline = not stage.parallel or self.executor is None or (alone and len(plan.todo) <= 1)
        summary = _run_stage(stage, plan, self.config, self.root, None if inline else self.executor,
                             self.options, self.abort)
        with self.lock:
            self.echo(summary.line())
            _update_manifest(self.root, self.config, stage, summary)
        stage.verify(self.root)
        return summary


@dataclass
class _Plan:
    """A stage's tasks, their keys, and the specs of those not done."""

    tasks: list[str]
    keys: dict[str, str]
    todo: list[TaskSpec]
    conf: dict
    plain: tuple
    device: str
    meter: Meter


def _plan(stage: Stage, config: BaseModel, root: Path, entries: tuple[StageEntry, ...]) -> _Plan:
    meter = Meter(tree=True).start()  # the stage's cost includes finding its tasks and hashing their inputs
    tasks = stage.tasks(root)
    conf = config.model_dump(mode="json")
    plain = tuple((e.name, e.section, e.stage_ref, e.config_ref) for e in entries)
    keys = {t: task_key(stage, root, t) for t in tasks}
    device = config.device if stage.uses_gpu else "cpu"
    todo = [TaskSpec(stage.name, t, keys[t], str(root), conf, device, plain,
                     scratch_key=task_key(stage, root, t, resuming=True),
                     threads=stage.threads if stage.parallel else 0,
                     gpus=int(stage.uses_gpu and config.device != "cpu"))
            for t in tasks if not is_done(root, stage.name, t, keys[t])]
    return _Plan(tasks, keys, todo, conf, plain, device, meter)


def _run_stage(stage: Stage, plan: _Plan, config: BaseModel, root: Path, executor,
               options: RunOptions, abort: threading.Event) -> StageSummary:
    tasks, keys, todo = plan.tasks, plan.keys, plan.todo
    bar = progress.bar(len(todo), stage.name, enabled=options.progress)
    if executor is not None:
        results = executor.map(execute_task, todo)
    else:  # in this process, where a long task may draw its own bar under the stage's. A parallel
        # stage's task keeps its declared threads, so its bits do not depend on where it ran;
        # a stage that is not parallel gets every core.
        todo = [replace(spec, step_bars=options.progress, threads=spec.threads if stage.parallel else 0)
                for spec in todo]
        results = map(execute_task, todo)
    for _ in results:
        bar.update(1)
        if abort.is_set():  # another stage failed: the tasks not yet started are left for the rerun
            close = getattr(results, "close", None)
            if close is not None:
                close()
            raise StageAborted(f"stage {stage.name!r} stopped: another stage failed")
    bar.close()
    # The gather step reruns whenever any task changed: its key is the set of task keys.
    finish_key = hashlib.sha256(
        (stage.fingerprint() + "".join(keys[t] for t in tasks)).encode()
    ).hexdigest()
    ran = len(todo)
    if type(stage).finish is not Stage.finish and not is_done(root, stage.name, FINISH, finish_key):
        execute_task(TaskSpec(stage.name, FINISH, finish_key, str(root), plan.conf, plan.device, plan.plain))
    _remove_orphans(root, stage.name, set(tasks) | {FINISH})
    # Totals over every task's marker, so they describe the dataset, not the last (resumed) run.
    stats: dict[str, float] = {}
    markers = [m for m in (read_marker(root, stage.name, t) for t in tasks + [FINISH]) if m is not None]
    for marker in markers:
        for k, v in marker.get("stats", {}).items():
            if isinstance(v, (int, float)):
                stats[k] = stats.get(k, 0) + v
    run = plan.meter.stop()
    costs = [m.get("cost", {}) for m in markers]
    cost = {"wall_s": run["wall_s"],
            "task_wall_s": round(sum(c.get("wall_s", 0.0) for c in costs), 3),
            "task_cpu_s": round(sum(c.get("cpu_s", 0.0) for c in costs), 3),
            # Tasks side by side add up (the driver's sample of itself and its workers, which
            # while stages run side by side holds theirs too); a task on another node is seen
            # only through its own peak.
            "peak_rss_mb": max([run["peak_rss_mb"]] + [c.get("peak_rss_mb", 0.0) for c in costs])}
    return StageSummary(stage.name, len(tasks), ran, run["wall_s"], stats, cost)


class StageAborted(RuntimeError):
    """A stage stopped feeding its tasks because another stage of the run failed."""


def _remove_orphans(root: Path, stage: str, tasks: set[str]) -> None:
    """Outputs of tasks the stage no longer has (fewer houses than last time) go, with their markers."""
    for marker in sorted((state_dir(root) / "done" / stage).glob("*.json")):
        if marker.stem in tasks:
            continue
        for rel in (read_marker(root, stage, marker.stem) or {}).get("outputs", {}):
            (root / rel).unlink(missing_ok=True)
        marker.unlink()


def _versions() -> dict[str, str]:
    from importlib import metadata

    names = ["envdream", "torch", "numpy", "open3d", "trimesh", "usd-core", "mcap", "ray"]
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def _update_manifest(root: Path, config: BaseModel, stage: Stage, summary: StageSummary) -> None:
    path = Dataset(root).manifest_path
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        manifest = {}
    manifest["config"] = config.model_dump(mode="json")
    manifest["versions"] = _versions()
    manifest["seed"] = config.seed
    hashes = {}
    for task in stage.tasks(root) + [FINISH]:
        marker = read_marker(root, summary.stage, task)
        if marker is not None:
            hashes[task] = {"key": marker["key"], "outputs": marker["outputs"]}
    previous = manifest.setdefault("stages", {}).get(summary.stage, {})
    # A run that found the stage up to date keeps the cost of the run that made its outputs.
    cost = summary.cost if summary.ran or "cost" not in previous else previous["cost"]
    manifest["stages"][summary.stage] = {
        "state": "done", "tasks": summary.tasks, "ran": summary.ran,
        "stats": summary.stats, "cost": cost,
        "fingerprint": stage.fingerprint(), "tasks_hashes": hashes,
    }
    atomic_write_json(path, manifest)


def stage_status(config: BaseModel, root: Path,
                 entries: tuple[StageEntry, ...] = tuple(ENTRIES)) -> list[tuple[str, int, int, str]]:
    """(stage, done, total, state) for ``envdream status``."""
    rows = []
    for e in entries:
        name = e.name
        stage = e.stage_class()(config)
        try:
            tasks = stage.tasks(root)
        except (DataError, OSError):  # inputs of earlier stages are missing
            rows.append((name, 0, 0, "waiting for inputs"))
            continue
        done = sum(is_done(root, name, t, task_key(stage, root, t)) for t in tasks)
        state = "done" if tasks and done == len(tasks) else ("partial" if done else "not run")
        rows.append((name, done, len(tasks), state))
    return rows
