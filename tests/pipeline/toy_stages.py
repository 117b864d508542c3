"""Two small stages for the runner's tests: defined here, not in the registry."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.registry import StageEntry
from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError, read_json


class MakeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    houses: int = Field(6, description="Number of toy houses.")
    values: int = Field(1000, description="Random values per house.")
    sleep: float = Field(0.0, description="Seconds each task sleeps (to be killed mid-stage).")
    label: str = Field("toy", description="Unused by make; the sum stage writes it beside each sum.")


class SumConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scale: float = Field(1.0, description="Multiplier of the sums.")


class MakeStage(Stage):
    name = "make"
    config_key = "make"
    reads = "nothing"
    writes = "toy/<house>.json, toy/<house>.npy"
    resume_across = frozenset({"sleep"})  # when a task finishes, not what it writes

    def tasks(self, root: Path) -> list[str]:
        return [f"house{i:02d}" for i in range(self.params.houses)]

    def run(self, ctx: TaskContext) -> dict:
        stale = sorted(p.name for p in ctx.scratch.parent.iterdir() if p != ctx.scratch)
        assert not stale, f"scratch of another key survived: {stale}"
        resumed = (ctx.scratch / "state.txt").is_file()
        (ctx.scratch / "state.txt").write_text("half done")  # what a trainer would resume from
        rng = np.random.default_rng(ctx.seed)
        values = rng.normal(size=self.params.values)
        ctx.write_json(f"toy/{ctx.task}.json", {"house": ctx.task, "values": values[:10].tolist()})
        time.sleep(self.params.sleep)
        if len(values):
            np.save(ctx.output(f"toy/{ctx.task}.npy"), values)
        return {"values": len(values), "resumed": int(resumed)}

    def finish(self, ctx: TaskContext) -> dict:
        ctx.write_text("toy/houses.txt", "\n".join(self.tasks(ctx.root)) + "\n")
        return {}


class SumStage(Stage):
    name = "sum"
    config_key = "sum"
    needs = ("make",)
    reads = "toy/<house>.json"
    writes = "sums/<house>.json"
    reads_config = ("make.label",)

    def tasks(self, root: Path) -> list[str]:
        return sorted(p.stem for p in (root / "toy").glob("*.json"))

    def inputs(self, root: Path, task: str) -> list[Path]:
        return [root / "toy" / f"{task}.json"]

    def run(self, ctx: TaskContext) -> dict:
        path = ctx.root / "toy" / f"{ctx.task}.json"
        rec = read_json(path)
        if not isinstance(rec.get("values"), list) or not all(isinstance(v, float) for v in rec["values"]):
            raise DataError(path, ctx.task, "values", "expected a list of numbers")
        ctx.write_json(f"sums/{ctx.task}.json", {"sum": sum(rec["values"]) * self.params.scale,
                                                 "label": self.setting("make.label")})
        return {"sums": 1}


class ProbeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tasks: int = Field(2, description="Number of probe tasks.")


class ProbeStage(Stage):
    """Records where and with what each task ran: the resources its executor gave it, and the
    file its own code was imported from (a Ray job ships the project; workers import that copy)."""

    name = "probe"
    config_key = "probe"
    threads = 2
    uses_gpu = True

    def tasks(self, root: Path) -> list[str]:
        return [f"probe{i}" for i in range(self.params.tasks)]

    def run(self, ctx: TaskContext) -> dict:
        import sys

        record = {"threads": ctx.threads, "device": ctx.device, "code": str(Path(__file__).resolve())}
        if "ray" in sys.modules and sys.modules["ray"].is_initialized():
            record["ray"] = sys.modules["ray"].get_runtime_context().get_assigned_resources()
        ctx.write_json(f"probe/{ctx.task}.json", record)
        return {}


class MeetConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    wait_s: float = Field(60.0, description="Seconds a task waits for the other stage's start mark.")


class _MeetStage(Stage):
    """One task that marks its start, then waits for the other stage's mark: the two meet only
    when they run at the same time (in sequence the first waits ``wait_s`` in vain)."""

    config_key = "meet"
    other: str

    def tasks(self, root: Path) -> list[str]:
        return ["meet"]

    def run(self, ctx: TaskContext) -> dict:
        marks = ctx.root / "marks"  # beside the dataset's outputs: the other stage must see it now
        marks.mkdir(exist_ok=True)
        (marks / self.name).touch()
        deadline = time.monotonic() + self.params.wait_s
        while not (marks / self.other).exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        ctx.write_json(f"meet/{self.name}.json", {"met": (marks / self.other).exists()})
        return {}


class LeftStage(_MeetStage):
    name, other = "left", "right"


class RightStage(_MeetStage):
    name, other = "right", "left"


class AfterStage(Stage):
    """Needs both meeting stages: it must not start before they have finished."""

    name = "after"
    config_key = "meet"
    needs = ("left", "right")

    def tasks(self, root: Path) -> list[str]:
        return ["after"]

    def run(self, ctx: TaskContext) -> dict:
        seen = sorted(p.name for p in (ctx.root / "meet").glob("*.json"))
        ctx.write_json("meet/after.json", {"saw": seen})
        return {}


class CensusStage(Stage):
    """Runs in the driver (not parallel) and counts the pool workers still alive there: the
    runner stops them first, so that their memory is this stage's."""

    name = "census"
    config_key = "meet"
    needs = ("make",)
    parallel = False

    def tasks(self, root: Path) -> list[str]:
        return ["census"]

    def run(self, ctx: TaskContext) -> dict:
        import psutil

        workers = [p for p in psutil.Process().children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]
        ctx.write_json("census.json", {"workers": len(workers)})
        return {}


ENTRIES = (
    StageEntry("make", "make", "tests.pipeline.toy_stages:MakeStage", "tests.pipeline.toy_stages:MakeConfig"),
    StageEntry("sum", "sum", "tests.pipeline.toy_stages:SumStage", "tests.pipeline.toy_stages:SumConfig"),
    StageEntry("probe", "probe", "tests.pipeline.toy_stages:ProbeStage", "tests.pipeline.toy_stages:ProbeConfig"),
    StageEntry("left", "meet", "tests.pipeline.toy_stages:LeftStage", "tests.pipeline.toy_stages:MeetConfig"),
    StageEntry("right", "meet", "tests.pipeline.toy_stages:RightStage", "tests.pipeline.toy_stages:MeetConfig"),
    StageEntry("after", "meet", "tests.pipeline.toy_stages:AfterStage", "tests.pipeline.toy_stages:MeetConfig"),
    StageEntry("census", "meet", "tests.pipeline.toy_stages:CensusStage", "tests.pipeline.toy_stages:MeetConfig"),
)


def config(**overrides):
    from pipeline.config import config_from_dict

    data = {"profile": "toy", "seed": 7}
    for key, value in overrides.items():
        section, field = key.split("__")
        data.setdefault(section, {})[field] = value
    return config_from_dict(data, ENTRIES)


def run(root: Path, executor: str = "local", workers: int = 2, stages=("make", "sum"), ray_address=None,
        **overrides):
    from pipeline.config import RunOptions
    from pipeline.runner import run_pipeline

    return run_pipeline(config(**overrides), root, list(stages),
                        RunOptions(executor=executor, workers=workers, progress=False, ray_address=ray_address),
                        entries=ENTRIES, echo=lambda line: None)


if __name__ == "__main__":  # the kill test's subprocess
    import sys

    run(Path(sys.argv[1]), workers=int(sys.argv[3]) if len(sys.argv) > 3 else 1, make__sleep=float(sys.argv[2]))
    print(json.dumps({"ok": True}))
