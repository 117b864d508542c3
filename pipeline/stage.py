"""The stage contract: a small class with one ``run`` over one unit of work.

A stage never imports Ray or the CLI. It reads what earlier stages wrote under the dataset
root and writes its own outputs through ``TaskContext.output``; the runner commits those files
(atomic rename) only when ``run`` returns, so a failed or killed task leaves nothing behind.
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from pydantic import BaseModel

from schemas.layout import Dataset


class CheckFailed(Exception):
    """A stage's check of the dataset failed (names the check); the run exits non-zero."""


@dataclass
class TaskContext:
    """What one task of one stage sees while it runs."""

    stage: str
    task: str
    root: Path
    """The dataset directory; read earlier stages' outputs from here."""
    staging: Path
    """Where this task's outputs go until the runner commits them."""
    seed: int
    """A seed derived from the run seed, the stage and the task: stable across reruns."""
    scratch: Path | None = None
    """State that must outlive a kill (a trainer's resume checkpoint). It belongs to this task's
    inputs and config: a task whose key changed starts with an empty one, and it is deleted once
    the task's outputs are committed."""
    device: str = "cpu"
    threads: int = 0
    """Threads this task may use (the executor splits the cores among its workers); 0: all."""
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("envdream"))

    @property
    def data(self) -> Dataset:
        """The dataset this task reads."""
        return Dataset(self.root)

    @property
    def out(self) -> Dataset:
        """The dataset layout rooted at this task's staging folder: outputs are named with it
        (``ctx.write_json(ctx.out.rooms_path(scan), ...)``) or by their path relative to the root."""
        return Dataset(self.staging)

    def output(self, rel: str | Path) -> Path:
        """A path to write the output ``rel`` to: relative to the dataset root, or a path of ``out``."""
        rel = Path(rel)
        if rel.is_relative_to(self.staging):
            # A path of ``out`` already starts with the staging folder; when the run's --out is a
            # relative path so is it, and joining it again would nest a second copy inside.
            rel = rel.relative_to(self.staging)
        path = self.staging / rel
        if not path.resolve().is_relative_to(self.staging.resolve()):
            raise ValueError(f"{path} is outside the task's staging folder {self.staging}")
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def write_bytes(self, rel: str | Path, data: bytes) -> Path:
        path = self.output(rel)
        path.write_bytes(data)
        return path

    def write_text(self, rel: str | Path, text: str) -> Path:
        return self.write_bytes(rel, text.encode("utf-8"))

    def write_json(self, rel: str | Path, obj: Any, indent: int | None = None) -> Path:
        return self.write_text(rel, json.dumps(obj, indent=indent, sort_keys=False))


class Stage:
    """Base class of every pipeline stage.

    Subclasses set ``name``, ``config_key`` (their section of ``PipelineConfig``), ``reads`` and
    ``writes`` (one line each, for ``envdream stages``) and implement ``tasks`` and ``run``.
    """

    name: ClassVar[str]
    config_key: ClassVar[str]
    reads: ClassVar[str] = ""
    writes: ClassVar[str] = ""
    needs: ClassVar[tuple[str, ...]] = ()
    """Stages whose outputs this one reads. The runner starts a stage once those of them that
    are in the run have finished, and runs stages that do not need each other side by side."""
    parallel: ClassVar[bool] = True
    """False for stages whose tasks must run in the main process (training uses all cores)."""
    threads: ClassVar[int] = 1
    """CPU threads one task of a parallel stage uses: executors run at most cores / threads
    tasks at once (local) or request that many CPUs per task (Ray)."""
    uses_gpu: ClassVar[bool] = False
    """Whether a task runs a model that should use a GPU when the config's device allows it:
    the local executor runs one such task at a time on a GPU machine, Ray requests a GPU for it."""
    reads_config: ClassVar[tuple[str, ...]] = ()
    """Fields of other stages' config sections this stage reads ("caption.instructions_per_path"):
    they enter its fingerprint, so changing one redoes the stage. Read them with ``setting``."""
    resume_across: ClassVar[frozenset[str]] = frozenset()
    """Config fields that decide where a task stops, not what it computes up to there (a trainer's
    step count): a task whose key changed only in these keeps its scratch folder and resumes."""

    def __init__(self, config: "BaseModel"):
        self.config = config
        self.params: BaseModel = getattr(config, self.config_key)

    def tasks(self, root: Path) -> list[str]:
        """The units of work, usually one per house (scan id)."""
        raise NotImplementedError

    def inputs(self, root: Path, task: str) -> list[Path]:
        """Files this task reads; their contents are hashed to decide whether to redo it."""
        return []

    def run(self, ctx: TaskContext) -> dict[str, float]:
        """Do one task; return stats (counts) for the per-stage summary."""
        raise NotImplementedError

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        """Optional gather step run once after all tasks (e.g. a list of every scan)."""
        return {}

    def verify(self, root: Path) -> None:
        """Optional check of the stage's committed outputs, run after the stage on every run (also
        when it was up to date); raises ``CheckFailed`` naming what failed."""

    def setting(self, dotted: str) -> Any:
        """The value of another section's field; it must be declared in ``reads_config``, so that
        no stage depends on a setting its fingerprint does not cover."""
        if dotted not in self.reads_config:
            raise RuntimeError(f"stage {self.name!r} reads {dotted!r} but does not declare it in reads_config")
        section, key = dotted.split(".", 1)
        value = getattr(getattr(self.config, section), key)
        return value.model_dump(mode="json") if isinstance(value, BaseModel) else value

    def task_fingerprint(self, task: str, leave_out: frozenset[str] = frozenset()) -> str:
        """The config part of one task's key: the stage's fingerprint, unless a stage whose
        tasks read different settings (validate: one agent's) narrows it."""
        return self.fingerprint(leave_out)

    def fingerprint(self, leave_out: frozenset[str] = frozenset()) -> str:
        """Hash of what, besides the inputs, decides this stage's outputs (less ``leave_out``)."""
        params = {k: v for k, v in self.params.model_dump(mode="json").items() if k not in leave_out}
        foreign = {d: self.setting(d) for d in self.reads_config}
        blob = json.dumps({"stage": self.name, "params": params, "reads_config": foreign, "seed": self.config.seed},
                          sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()
