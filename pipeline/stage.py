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

    def output(self, rel: str | Path) -> Path:
        """A path to write the output ``rel`` (relative to the dataset root) to."""
        path = self.staging / rel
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
    parallel: ClassVar[bool] = True
    """False for stages whose tasks must run in the main process (training uses all cores)."""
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

    def fingerprint(self, leave_out: frozenset[str] = frozenset()) -> str:
        """Hash of what, besides the inputs, decides this stage's outputs (less ``leave_out``)."""
        params = {k: v for k, v in self.params.model_dump(mode="json").items() if k not in leave_out}
        blob = json.dumps({"stage": self.name, "params": params, "seed": self.config.seed}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()
