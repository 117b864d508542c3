"""Stage ``validate``: does the generated data help? (docs/validation.md sections 3 and 5)

One task per (agent, condition, seed): train the agent on the condition's data to the plateau
of its val_seen SPL (every ``select_every`` updates a fixed val_seen subset is scored, the best
checkpoint is kept, the run stops after ``patience`` evaluations without a better one or at the
agent's cap ``updates``; val_unseen is recorded on the curve and never selects), restore the best
checkpoint and score it on ``val_seen`` (paths of the training houses held out of training) and
``val_unseen`` (the held-out houses). The agents (``agents``) are
KED's two backbones and the seed papers' agents, each in its own action space; an agent that
finds objects (SSR) trains and is scored on object-goal episodes instead (``stages.nav.tasks``:
conditions S and S+G, SR / SPL in metres and actions, without DONE); with
``ablations`` each agent's key ablation switch, or all of them (``agents.ABLATIONS``), also train on condition S,
as tasks ``<agent>@<setting>=<value>_S_seed<k>``, and switches that act only at inference
(KIM-Net's self-correction) are scored on every run of the agent, on the same episodes.
Conditions:

* ``S``   source only (``R2R_train`` minus val_seen);
* ``S+G`` source + generated houses (KED), a source and a pool batch per update (``schedule``
  accumulate, the default) or alternating 1:1 (alternate);
* ``S+B`` source + speaker-captioned new paths in the source houses (EnvDrop's back-translation);
* ``S+Gf`` source + the generated pairs the ``filter`` stage's follower kept (the data flywheel;
  read from ``annotations/R2R_generated_filtered.json``).

Controls, opt-in (docs/validation.md section 5), each saying why S+G does or does not help:

* ``S+T``  a perfect dreamer: S+G's paths and speaker instructions on the ground-truth re-renders
  of the dreamt houses (the ``truth`` stage's ``features/clip-truth.hdf5``);
* ``S+Go`` perfect language: S+G's paths with the world's seed instructions, written from the
  truth of the dreamt houses (``stages.nav.data.seed_instruction_episodes``);
* ``S+Gs`` the amount: S+G's pool subsampled to the S+B pool's size;
* ``S-R``  the positive control as a scaling curve: S on half of the train houses (S - S-R is
  what R more source houses with seed instructions add).

Every task writes its per-episode scores, so ``finish`` can bootstrap over seeds and houses:
``validate/metrics.json`` (``results``), the learning curves figure, and the sanity rows (random
walk, stop at the start). The stage is opt-in (``make validate``): ``envdream run`` without
``--stages`` leaves it out, since it trains agents for tens of minutes.
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from pipeline.progress import step_range
from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.layout import LAYOUT, Dataset
from stages.nav import data as vdata
from stages.nav.agents import ABLATIONS, AGENTS, INFERENCE_SWITCHES, agent_config, switch_overrides
from stages.nav.episodes import ObjectGoalConfig

Condition = Literal["S", "S+G", "S+B", "S+Gf", "S+T", "S+Go", "S+Gs", "S-R"]


class ValidateConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    agents: list[Literal["envdrop", "vlnbert", "cnngru", "kimnet", "ssr", "khvr"]] = Field(
        ["envdrop", "vlnbert", "cnngru", "kimnet", "ssr", "khvr"], description="Agents to train (stages.nav.agents).")
    conditions: list[Condition] = Field(["S", "S+B", "S+G"], description="Training data conditions (S first); the "
                                        "controls S+T, S+Go, S+Gs, S-R are opt-in (module docstring).")
    agent_conditions: dict[str, list[Condition]] = Field(
        {"cnngru": ["S", "S+G"], "kimnet": ["S", "S+G"]},
        description="An agent's own conditions, where not ``conditions`` (run only those also in "
                    "``conditions``). The seed agents 000 and 001 skip S+B: their papers do not back-translate, "
                    "and the 90-minute budget of all six agents has no room for it.")
    seeds: int = Field(2, ge=1, description="Training seeds per (agent, condition). The plan asked 3-5; 2 keep "
                                            "all six agents' make validate within 90 min on 2 cores (3: about 2 h).")
    updates: dict[str, int] = Field({"envdrop": 600, "vlnbert": 200, "cnngru": 1000, "kimnet": 300, "ssr": 1000,
                                     "khvr": 100},
                                    description="The cap of updates per agent, the same for every condition (a run "
                                                "stops earlier after ``patience``). docs/validation.md 3.7's rule: "
                                                "updates x s/update <= 240 s with two runs side by side on 2 cores "
                                                "(VLN-BERT 1.3 s and KHVR 2.6 s an update, measured so).")
    select_every: int = Field(100, ge=0, description="Updates between evaluations: the val_seen subset's SPL selects "
                              "the checkpoint, val_unseen is only recorded on the curve (0: none, the last weights "
                              "are scored).")
    select_episodes: int = Field(200, ge=1, description="Episodes of each split an evaluation scores (evenly "
                                 "spaced, the same every time).")
    patience: int = Field(5, ge=0, description="Evaluations (not updates) without a better val_seen SPL before a "
                          "run stops (0: train to the cap).")
    schedule: Literal["accumulate", "alternate"] = Field(
        "accumulate", description="Augmented conditions: accumulate, one source and one pool batch per update "
                                  "(EnvDrop's --accumulateGrad: every condition sees S's source batches); or "
                                  "alternate, source and pool batches 1:1, each its own update.")
    pool_il_scale: float = Field(3.0, ge=0, description="A pool batch's IL weight over a source batch's (il+a2c "
                                 "recipe with A2C): EnvDrop's ml_weight 0.6 for augmented, 0.2 for source batches.")
    batch_size: int = Field(32, description="Episodes per update.")
    rl: bool = Field(True, description="A2C on sampled actions besides IL (EnvDrop's and VLN-BERT's training).")
    agent: dict[str, dict] = Field({}, description="Per-agent setting overrides, e.g. {envdrop: {envdrop: none}} "
                                                   "removes environmental dropout.")
    ablations: Literal["none", "key", "all"] = Field(
        "key", description="Ablation switches trained on condition S: none; key, each agent's first (the one "
                           "that removes its key idea, agents.ABLATIONS); or all of them.")
    objectgoal: ObjectGoalConfig = Field(ObjectGoalConfig(), description="Object-goal episodes of the agents that "
                                         "find objects (SSR; docs/validation.md section 4).")
    objectgoal_val_seen_every: int = Field(10, ge=2, description="Every k-th object-goal episode of a train house "
                                           "is held out as val_seen.")
    ablation_seeds: int = Field(1, ge=1, description="Seeds per ablation run.")
    episodes_from: Literal["mcap", "r2r"] = Field(
        "r2r", description="Read training episodes from the R2R JSON (annotations/) or the MCAP shards (their "
                           "/episode records; the same episodes, tests/stages/nav/test_validate_stage.py). "
                           "The JSON reads in 0.2 s, the shards in 10-20 s per split of the validation-sized dataset.")
    val_seen_paths: int = Field(4, description="Paths of each train house held out as val_seen.")
    val_seen_r2r: str = Field("", description="An R2R file whose episodes in the train houses are val_seen instead "
                                              "(nothing is then held out of training; the twin profile: R2R_val_seen.json).")
    backtranslate_paths: int = Field(3000, description="New paths in the train houses the speaker captions (S+B).")
    backtranslate_dropout: float = Field(0.4, description="Environmental dropout of the S+B speaker and follower.")
    bootstrap: int = Field(10_000, description="Bootstrap replicates of the intervals.")

    @field_validator("agent_conditions")
    @classmethod
    def _known_agents(cls, value: dict) -> dict:
        unknown = sorted(set(value) - set(AGENTS))
        if unknown:
            raise ValueError(f"unknown agent(s) {', '.join(unknown)}; agents are: {', '.join(AGENTS)}")
        return value


def task_name(agent: str, condition: str, seed: int, switch: str = "") -> str:
    return f"{agent}@{switch}_{condition}_seed{seed}" if switch else f"{agent}_{condition}_seed{seed}"


def parse_task(task: str) -> tuple[str, str, int, str]:
    """(agent, condition, seed, ablation switch or "") of a task name."""
    spec, condition, seed = task.rsplit("_", 2)
    agent, _, switch = spec.partition("@")
    return agent, condition, int(seed.removeprefix("seed")), switch


# The settings that provably do not change one run: which runs exist (agents, conditions, seeds,
# ablations), the other agents' entries of the per-agent maps (the run's own entries are in its
# fingerprint), and the bootstrap of ``finish``. Every other field, a new one included, redoes
# the runs when it changes.
_NOT_RUN_FIELDS = frozenset({"agents", "conditions", "agent_conditions", "seeds", "ablations", "ablation_seeds",
                             "updates", "agent", "bootstrap"})
OBJECTGOAL_CONDITIONS = ("S", "S+G")
"""Object goals in the source houses, or in the source and generated houses (S+B does not apply)."""


class ValidateStage(Stage):
    name = "validate"
    needs = ("train-speaker", "caption", "features", "filter", "export", "views", "truth")
    config_key = "validation"
    reads = ("features/clip.hdf5, annotations/, shards/, connectivity/, checkpoints/speaker.pt; S+T "
             "features/clip-truth.hdf5, S+Go houses/ and manifest.json")
    writes = (f"{LAYOUT.validate_run_path('<agent>_<condition>_seed<k>')}, {LAYOUT.validate_metrics_path}, "
              f"{LAYOUT.validate_curves_path}")
    threads = 1  # one single-threaded run per core (docs/validation.md 3.7)
    uses_gpu = True  # with a GPU (device auto or cuda) the runs go on it, one at a time

    def tasks(self, root: Path) -> list[str]:
        p = self.params
        vdata.check_dataset(root, p.conditions, p.episodes_from, views=any(AGENTS[a][1].views for a in p.agents))
        out = [task_name(a, c, s) for a in p.agents for c in p.conditions for s in range(p.seeds)
               if (c in OBJECTGOAL_CONDITIONS or not AGENTS[a][1].objectgoal)
               and c in p.agent_conditions.get(a, p.conditions)]
        if p.ablations != "none":
            out += [task_name(a, "S", s, sw) for a in p.agents
                    for sw in ABLATIONS[a][:1 if p.ablations == "key" else None] for s in range(p.ablation_seeds)]
        return out

    def task_fingerprint(self, task: str, leave_out: frozenset[str] = frozenset()) -> str:
        agent, _, _, _ = parse_task(task)
        p = self.params
        blob = json.dumps({"stage": self.name, "seed": self.config.seed, "updates": p.updates.get(agent),
                           "agent": p.agent.get(agent, {}), **p.model_dump(mode="json", exclude=set(_NOT_RUN_FIELDS))},
                          sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()

    def inputs(self, root: Path, task: str) -> list[Path]:
        ds = Dataset(root)
        agent, condition, _, _ = parse_task(task)
        files = list(vdata.run_inputs(ds, condition)) + [ds.connectivity_path(s) for s in ds.scans()]
        if self.params.val_seen_r2r:
            files.append(Path(self.params.val_seen_r2r))
        if AGENTS[agent][1].views:
            files += [ds.view_table_path(s) for s in ds.scans()]
        if AGENTS[agent][1].objectgoal or condition == "S+Go":
            files += [ds.house_path(s) for s in ds.scans()]
        if AGENTS[agent][1].text:
            files.append(ds.checkpoint_path("clip"))
        if self.params.episodes_from == "mcap":
            files += sorted(ds.shards_dir.glob("*.mcap"))
        return sorted(set(files))

    # -- one run -------------------------------------------------------------------------------

    def run(self, ctx: TaskContext) -> dict[str, float]:
        """Train the task's agent on its condition's data and score it; the agent's task
        (``stages.nav.tasks``: instructions or object goals) decides the episodes, the
        environment and the scores."""
        import dataclasses

        from stages.nav.tasks import instruction_run, objectgoal_run
        from stages.nav.train import Selection, train

        p = self.params
        agent, condition, seed, switch = parse_task(ctx.task)
        updates = p.updates.get(agent)
        if updates is None:
            raise CheckFailed(f"validation.updates has no count for agent {agent!r}")
        cfg = agent_config(agent, {**p.agent.get(agent, {}), **(switch_overrides(agent, switch) if switch else {})})
        setup = objectgoal_run if AGENTS[agent][1].objectgoal else instruction_run
        r = setup(ctx.data, p, agent, condition, cfg, ctx.seed, ctx.device)
        policy = r.policy

        subsets = {s: eps[:: max(1, len(eps) // p.select_episodes)][:p.select_episodes]
                   for s, eps in r.splits.items()}  # fixed: the same episodes at every evaluation
        if p.select_every and not subsets["val_seen"]:
            raise CheckFailed(f"{ctx.task}: no val_seen episodes to select the checkpoint on")
        # Selection reads val_seen only; val_unseen is scored for the curve by a separate callback.
        select = Selection(p.select_every, p.patience, seen=lambda policy: r.point(policy, subsets["val_seen"]),
                           watch=lambda policy: {s: r.point(policy, eps) for s, eps in subsets.items()
                                                 if s != "val_seen"})

        bar_steps = iter(step_range(0, getattr(cfg, "pretrain_updates", 0) + updates, f"{ctx.task}"))
        t1 = time.perf_counter()
        curves = train(policy, cfg, r.env, r.train, r.pool, updates, p.batch_size, ctx.seed, rl=p.rl,
                       schedule=p.schedule, pool_il_scale=p.pool_il_scale, select=select,
                       progress=lambda _: next(bar_steps, None))
        train_s = time.perf_counter() - t1
        t2 = time.perf_counter()
        splits = r.score(policy)
        result = {"agent": f"{agent}@{switch}" if switch else agent, "base_agent": agent, "switch": switch,
                  "condition": condition, "seed": seed, "updates": updates, "updates_run": curves.updates_run,
                  "updates_to_best": curves.updates_to_best, "stopped": curves.stopped, "schedule": p.schedule,
                  **r.extra(),
                  "config": {k: v for k, v in vars(cfg).items()},
                  "parameters": sum(x.numel() for x in policy.parameters()),
                  "train_episodes": len(r.train), "pool_episodes": len(r.pool) if r.pool is not None else 0,
                  "curves": curves.as_dict(), "splits": splits, "inference": {}}
        # Switches that act only at inference, scored on the same trained weights.
        for sw in [] if switch else INFERENCE_SWITCHES.get(agent, []):
            policy.cfg = dataclasses.replace(cfg, **switch_overrides(agent, sw))
            result["inference"][sw] = r.score(policy)
            policy.cfg = cfg
        result["seconds"] = {"pool": round(r.pool_s, 2), "train": round(train_s, 2),
                             "evaluate": round(time.perf_counter() - t2, 2)}
        ctx.write_json(ctx.out.validate_run_path(ctx.task), result)
        return {"runs": 1, "updates": curves.updates_run}

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        from stages.validate.results import summarise_runs, write_curves

        runs = [json.loads(ctx.data.validate_run_path(t).read_text()) for t in self.tasks(ctx.root)]
        metrics = summarise_runs(ctx.data, runs, self.params)
        ctx.write_json(ctx.out.validate_metrics_path, metrics, indent=1)
        write_curves(runs, ctx.output(ctx.out.validate_curves_path))
        return {}

    def verify(self, root: Path) -> None:
        if not Dataset(root).validate_metrics_path.exists():
            raise CheckFailed(f"{LAYOUT.validate_metrics_path} missing after the validate stage")
