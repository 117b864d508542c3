"""Stage ``validate``: does the generated data help? (VALIDATION.md sections 3 and 5)

One task per (agent, condition, seed): train the agent for the agent's fixed number of
updates on the condition's data and score it on ``val_seen`` (paths of the training houses held
out of training) and ``val_unseen`` (the held-out houses). The agents (``agents``) are
KED's two backbones and the seed papers' agents, each in its own action space; an agent that
finds objects (SSR) trains and is scored on object-goal episodes instead (``_run_objectgoal``:
conditions S and S+G, SR / SPL in metres and actions, without DONE); with
``ablations`` each agent's key ablation switch, or all of them (``agents.ABLATIONS``), also train on condition S,
as tasks ``<agent>@<setting>=<value>_S_seed<k>``, and switches that act only at inference
(KIM-Net's self-correction) are scored on every run of the agent, on the same episodes.
Conditions:

* ``S``   source only (``R2R_train`` minus val_seen);
* ``S+G`` source + generated houses (KED), batches alternating 1:1;
* ``S+B`` source + speaker-captioned new paths in the source houses (EnvDrop's back-translation);
* ``S+Gf`` source + the generated pairs the ``filter`` stage's follower kept (the data flywheel;
  read from ``annotations/R2R_generated_filtered.json``).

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

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator

from pipeline.progress import step_range
from pipeline.stage import CheckFailed, Stage, TaskContext
from schemas.layout import Dataset
from stages.nav import data as vdata
from stages.nav.agents import ABLATIONS, AGENTS, INFERENCE_SWITCHES, agent_config, make_policy, switch_overrides
from stages.nav.agents.common import SUCCESS_M
from stages.nav.episodes import ObjectGoalConfig
from stages.nav.metrics import METRICS

Condition = Literal["S", "S+G", "S+B", "S+Gf"]
RUNS = "validate/runs"
METRICS_FILE = "validate/metrics.json"
CURVES_PNG = "validate/learning_curves.png"


class ValidateConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    agents: list[Literal["envdrop", "vlnbert", "cnngru", "kimnet", "ssr", "khvr"]] = Field(
        ["envdrop", "vlnbert", "cnngru", "kimnet", "ssr", "khvr"], description="Agents to train (stages.nav.agents).")
    conditions: list[Condition] = Field(["S", "S+B", "S+G"], description="Training data conditions (S first).")
    agent_conditions: dict[str, list[Condition]] = Field(
        {"cnngru": ["S", "S+G"], "kimnet": ["S", "S+G"]},
        description="An agent's own conditions, where not ``conditions`` (run only those also in "
                    "``conditions``). The seed agents 000 and 001 skip S+B: their papers do not back-translate, "
                    "and the 90-minute budget of all six agents has no room for it.")
    seeds: int = Field(2, ge=1, description="Training seeds per (agent, condition). VALIDATION.md asks 3-5; 2 keep "
                                            "all six agents' make validate within 90 min on 2 cores (3: about 2 h).")
    updates: dict[str, int] = Field({"envdrop": 600, "vlnbert": 200, "cnngru": 1000, "kimnet": 300, "ssr": 1000,
                                     "khvr": 100},
                                    description="Updates per agent, the same for every condition. VALIDATION.md 3.7's "
                                                "rule: updates x s/update <= 240 s with two runs side by side on 2 "
                                                "cores (VLN-BERT 1.3 s and KHVR 2.6 s an update, measured so).")
    batch_size: int = Field(32, description="Episodes per update.")
    rl: bool = Field(True, description="A2C on sampled actions besides IL (EnvDrop's and VLN-BERT's training).")
    agent: dict[str, dict] = Field({}, description="Per-agent setting overrides, e.g. {envdrop: {envdrop: none}} "
                                                   "removes environmental dropout.")
    ablations: Literal["none", "key", "all"] = Field(
        "key", description="Ablation switches trained on condition S: none; key, each agent's first (the one "
                           "that removes its key idea, agents.ABLATIONS); or all of them.")
    objectgoal: ObjectGoalConfig = Field(ObjectGoalConfig(), description="Object-goal episodes of the agents that "
                                         "find objects (SSR; VALIDATION.md section 4).")
    objectgoal_val_seen_every: int = Field(10, ge=2, description="Every k-th object-goal episode of a train house "
                                           "is held out as val_seen.")
    ablation_seeds: int = Field(1, ge=1, description="Seeds per ablation run.")
    episodes_from: Literal["mcap", "r2r"] = Field(
        "r2r", description="Read training episodes from the R2R JSON (annotations/) or the MCAP shards (their "
                           "/episode records; the same episodes, tests/stages/nav/test_validate_stage.py). "
                           "The JSON reads in 0.2 s, the shards in 10-20 s per split of the validation-sized dataset.")
    val_seen_paths: int = Field(4, description="Paths of each train house held out as val_seen.")
    backtranslate_paths: int = Field(3000, description="New paths in the train houses the speaker captions (S+B).")
    backtranslate_dropout: float = Field(0.4, description="Environmental dropout of the S+B speaker and follower.")
    curve_every: int = Field(100, description="Updates between learning-curve evaluations (0: none).")
    curve_episodes: int = Field(200, description="Episodes of each split a learning-curve point scores.")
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


# What a run computes besides its agent's settings: a change to another agent's settings, to
# the list of agents or seeds, or to the bootstrap redoes no run.
_RUN_FIELDS = ("batch_size", "rl", "episodes_from", "val_seen_paths", "backtranslate_paths",
               "backtranslate_dropout", "curve_every", "curve_episodes", "objectgoal", "objectgoal_val_seen_every")
OBJECTGOAL_CONDITIONS = ("S", "S+G")
"""Object goals in the source houses, or in the source and generated houses (S+B does not apply)."""


def run_path(task: str) -> str:
    return f"{RUNS}/{task}.json"


class ValidateStage(Stage):
    name = "validate"
    needs = ("train-speaker", "caption", "features", "filter", "export", "views")
    config_key = "validation"
    reads = "features/clip.hdf5, annotations/, shards/, connectivity/, checkpoints/speaker.pt"
    writes = f"{RUNS}/<agent>_<condition>_seed<k>.json, {METRICS_FILE}, {CURVES_PNG}"
    threads = 1  # one single-threaded run per core (VALIDATION.md 3.7)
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
                           "agent": p.agent.get(agent, {}), **p.model_dump(mode="json", include=set(_RUN_FIELDS))},
                          sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()

    def inputs(self, root: Path, task: str) -> list[Path]:
        from stages.views.stage import table_path

        ds = Dataset(root)
        agent, condition, _, _ = parse_task(task)
        files = [ds.root / rel for rel in vdata.REQUIRED] + [ds.connectivity_path(s) for s in ds.scans()]
        if AGENTS[agent][1].views:
            files += [ds.root / table_path(s) for s in ds.scans()]
        if AGENTS[agent][1].objectgoal:
            files += [ds.house_path(s) for s in ds.scans()]
        if AGENTS[agent][1].text:
            files.append(ds.root / "checkpoints" / "clip.pt")
        files += [ds.root / rel for rel in vdata.FOR_CONDITION.get(condition, {})]
        if self.params.episodes_from == "mcap":
            files += sorted((ds.root / "shards").glob("*.mcap"))
        return sorted(set(files))

    # -- one run -------------------------------------------------------------------------------

    def run(self, ctx: TaskContext) -> dict[str, float]:
        import dataclasses

        from stages.nav.envdata import EnvData, speaker_tokenizer
        from stages.nav.env import GraphNavEnv, r2r_episodes
        from stages.nav.evaluate import R2REvaluation
        from stages.nav.agents.common import predict
        from stages.nav.train import Pool, train
        from stages.views.stage import load_view_tables

        p = self.params
        agent, condition, seed, switch = parse_task(ctx.task)
        kind = AGENTS[agent][1]
        if kind.objectgoal:
            return self._run_objectgoal(ctx)
        ds = ctx.data
        _, val_seen_r2r = vdata.split_val_seen(ds.episodes("train"), p.val_seen_paths)
        unseen_r2r = ds.episodes("heldout")
        held = {e.path_id for e in val_seen_r2r}
        source = [e for e in vdata.training_episodes(ds.root, "train", p.episodes_from)
                  if int(e.instr_id.rsplit("_", 1)[0]) not in held]
        generated = []
        if condition == "S+G":
            generated = vdata.training_episodes(ds.root, "generated", p.episodes_from)
        elif condition == "S+Gf":  # the filtered pairs are not in the MCAP shards
            generated = vdata.json_episodes(ds.root, "generated_filtered")
        scans = sorted({e.scan for e in source} | {e.scan for e in unseen_r2r} | {e.scan for e in generated})
        views = load_view_tables(ds.root, scans) if kind.views else None
        data = EnvData.from_dataset(ds, scans, views=views)
        tokenizer = speaker_tokenizer(ds)
        env = GraphNavEnv(data, kind.space, backward=kind.backward, tokenizer=tokenizer, depth=kind.views,
                          objects=kind.views, device=ctx.device)
        cfg = agent_config(agent, {**p.agent.get(agent, {}), **(switch_overrides(agent, switch) if switch else {})})
        torch.manual_seed(ctx.seed)
        text = None
        if kind.text:
            from stages.clip.model import load_clip

            text = load_clip(ds.root / "checkpoints" / "clip.pt").encode_text
        policy = make_policy(agent, cfg, len(tokenizer), data.features.shape[-1], 4 * env.tile,
                             text_encoder=text).to(ctx.device)

        t0 = time.perf_counter()
        pool = None
        if condition in ("S+G", "S+Gf"):
            pool = Pool.plain(generated)
        elif condition == "S+B":
            records = vdata.backtranslation_paths(ds, ds.houses(["train"]), ds.episodes("train"),
                                                  p.backtranslate_paths, ctx.seed)
            pool = Pool(vdata.backtranslate(ds, records, p.batch_size, p.backtranslate_dropout, ctx.seed))
        pool_s = time.perf_counter() - t0

        splits = {"val_seen": val_seen_r2r, "val_unseen": unseen_r2r}
        evals = {s: R2REvaluation(eps, data.graphs) for s, eps in splits.items()}
        episodes = {s: r2r_episodes(eps) for s, eps in splits.items()}

        def curve_point(policy) -> dict:
            """SR on an evenly spaced subset of each split (a learning-curve point)."""
            out = {}
            for s, eps in episodes.items():
                few = eps[:: max(1, len(eps) // p.curve_episodes)][:p.curve_episodes]
                out[s] = _success_rate(data, few, *predict(policy, env, few))
            return out

        def score(policy) -> dict:
            out = {}
            for s, eps in episodes.items():
                res = evals[s].score_arrays(*predict(policy, env, eps))
                out[s] = {"instr_ids": res.instr_ids, "houses": res.houses,
                          "scores": {m: np.round(res.scores[m], 5).tolist() for m in METRICS},
                          "summary": res.summary}
            return out

        updates = p.updates.get(agent)
        if updates is None:
            raise CheckFailed(f"validation.updates has no count for agent {agent!r}")
        bar_steps = iter(step_range(0, getattr(cfg, "pretrain_updates", 0) + updates, f"{ctx.task}"))
        t1 = time.perf_counter()
        curves = train(policy, cfg, env, source, pool, updates, p.batch_size, ctx.seed, rl=p.rl,
                       curve_every=p.curve_every, evaluate=curve_point, progress=lambda _: next(bar_steps, None))
        train_s = time.perf_counter() - t1
        t2 = time.perf_counter()
        result = {"agent": f"{agent}@{switch}" if switch else agent, "base_agent": agent, "switch": switch,
                  "condition": condition, "seed": seed, "updates": updates,
                  "config": {k: v for k, v in vars(cfg).items()},
                  "parameters": sum(x.numel() for x in policy.parameters()),
                  "train_episodes": len(source), "pool_episodes": len(pool) if pool is not None else 0,
                  "curves": curves.as_dict(), "splits": score(policy), "inference": {}}
        # Switches that act only at inference, scored on the same trained weights.
        for sw in [] if switch else INFERENCE_SWITCHES.get(agent, []):
            policy.cfg = dataclasses.replace(cfg, **switch_overrides(agent, sw))
            result["inference"][sw] = score(policy)
            policy.cfg = cfg
        result["seconds"] = {"pool": round(pool_s, 2), "train": round(train_s, 2),
                             "evaluate": round(time.perf_counter() - t2, 2)}
        ctx.write_json(run_path(ctx.task), result)
        return {"runs": 1, "updates": updates}

    def _run_objectgoal(self, ctx: TaskContext) -> dict[str, float]:
        """An object-goal agent's run (SSR): episodes in the source (and generated) houses,
        scored on held-out train-house episodes (val_seen) and the held-out houses (val_unseen)
        by SR / SPL in metres and in actions, at 1.5 m and 3 m, and without DONE."""
        from stages.clip.model import load_clip
        from stages.nav.agents.common import rollout
        from stages.nav.agents.ssr import ACTIONS as SSR_ACTIONS
        from stages.nav.envdata import EnvData
        from stages.nav.env import GraphNavEnv
        from stages.nav.episodes import goal_categories, house_episodes, nav_episodes, objectgoal_scores, summarise_objectgoal
        from stages.nav.train import Pool, train
        from stages.views.stage import load_view_tables

        p = self.params
        og = p.objectgoal
        agent, condition, seed, switch = parse_task(ctx.task)
        ds = ctx.data
        houses = {s: ds.houses([s]) for s in ("train", "heldout", "generated")}
        scans = sorted(houses["train"] + houses["heldout"] + (houses["generated"] if condition == "S+G" else []))
        data = EnvData.from_dataset(ds, scans, views=load_view_tables(ds.root, scans))
        categories = goal_categories(ds, og)
        if not categories:
            raise CheckFailed(f"no object-goal class is in {og.min_train_houses} train and {og.min_heldout_houses} "
                              "held-out houses (validation.objectgoal)")
        by_house = {s: house_episodes(ds, data, s, categories, og).episodes for s in scans}
        k = p.objectgoal_val_seen_every
        train_og = [e for s in houses["train"] for i, e in enumerate(by_house[s]) if i % k]
        splits = {"val_seen": [e for s in houses["train"] for i, e in enumerate(by_house[s]) if not i % k],
                  "val_unseen": [e for s in houses["heldout"] for e in by_house[s]]}
        generated = [e for s in houses["generated"] for e in by_house.get(s, [])]
        env = GraphNavEnv(data, "lowlevel", max_steps=og.max_actions, depth=True, objects=True, device=ctx.device)
        oracle = GraphNavEnv(data, "lowlevel", max_steps=og.max_actions, depth=True, objects=True, device=ctx.device,
                             stop_on_success=True)
        cfg = agent_config(agent, {**p.agent.get(agent, {}), **(switch_overrides(agent, switch) if switch else {})})
        clip = load_clip(ds.root / "checkpoints" / "clip.pt")
        torch.manual_seed(ctx.seed)
        policy = make_policy(agent, cfg, 1, data.features.shape[-1], 4 * env.tile,
                             text_encoder=clip.encode_text).to(ctx.device)

        def walk(e, episodes):
            """Greedy rollouts of ``episodes``: (flat, lengths), final views, stopped, steps."""
            was = policy.training
            policy.eval()
            parts = []
            with torch.no_grad():
                for lo in range(0, len(episodes), 256):
                    rollout(policy, e, nav_episodes(episodes[lo:lo + 256]), "argmax")
                    parts.append((*e.paths(), e.final_views(), e.stopped.copy(), e.steps.copy()))
            policy.train(was)
            return ((np.concatenate([q[0] for q in parts]), np.concatenate([q[1] for q in parts])),
                    *(np.concatenate([q[i] for q in parts]) for i in (2, 3, 4)))

        def curve_point(policy) -> dict:
            out = {}
            for s, eps in splits.items():
                few = eps[:: max(1, len(eps) // p.curve_episodes)][:p.curve_episodes]
                out[s] = float(objectgoal_scores(few, data, *walk(env, few))["SR"].mean()) if few else float("nan")
            return out

        updates = p.updates.get(agent)
        if updates is None:
            raise CheckFailed(f"validation.updates has no count for agent {agent!r}")
        pool = Pool.plain(nav_episodes(generated)) if condition == "S+G" else None
        bar_steps = iter(step_range(0, getattr(cfg, "pretrain_updates", 0) + updates, f"{ctx.task}"))
        t1 = time.perf_counter()
        curves = train(policy, cfg, env, nav_episodes(train_og), pool, updates, p.batch_size, ctx.seed,
                       curve_every=p.curve_every, evaluate=curve_point, progress=lambda _: next(bar_steps, None))
        train_s = time.perf_counter() - t1
        t2 = time.perf_counter()
        result_splits = {}
        for s, eps in splits.items():
            trajectories = walk(env, eps)
            sc = objectgoal_scores(eps, data, *trajectories)
            wide = objectgoal_scores(eps, data, *trajectories, secondary=True)
            no_done = objectgoal_scores(eps, data, *walk(oracle, eps))
            scores = {**{m: sc[m] for m in ("TL", "NE", "SR", "SPL", "SPL_actions")}, "SR_3m": wide["SR"],
                      "SR_without_DONE": no_done["SR"], "SPL_without_DONE": no_done["SPL"]}
            summary = {**{m: float(v.mean()) for m, v in scores.items()}, **summarise_objectgoal(sc)}
            result_splits[s] = {"instr_ids": [e.episode_id for e in eps], "houses": [e.scan for e in eps],
                                "scores": {m: np.round(v, 5).tolist() for m, v in scores.items()}, "summary": summary}
        rng = np.random.default_rng(0)  # the random policy: uniform over the six actions, fixed seed
        eps = splits["val_unseen"]
        obs = env.reset(nav_episodes(eps))
        choices = np.array([int(a) for a in SSR_ACTIONS])
        while len(obs):
            obs = env.step(rng.choice(choices, len(obs)))
        random_actions = summarise_objectgoal(objectgoal_scores(eps, data, env.paths(), env.final_views(),
                                                                env.stopped, env.steps))
        result = {"agent": f"{agent}@{switch}" if switch else agent, "base_agent": agent, "switch": switch,
                  "condition": condition, "seed": seed, "updates": updates, "task": "objectgoal",
                  "random_actions": random_actions,
                  "config": {k: v for k, v in vars(cfg).items()},
                  "parameters": sum(x.numel() for x in policy.parameters()),
                  "train_episodes": len(train_og), "pool_episodes": len(generated) if pool is not None else 0,
                  "curves": curves.as_dict(), "splits": result_splits, "inference": {},
                  "seconds": {"pool": 0.0, "train": round(train_s, 2), "evaluate": round(time.perf_counter() - t2, 2)}}
        ctx.write_json(run_path(ctx.task), result)
        return {"runs": 1, "updates": updates}

    def finish(self, ctx: TaskContext) -> dict[str, float]:
        from stages.validate.results import summarise_runs, write_curves

        runs = [json.loads((ctx.root / run_path(t)).read_text()) for t in self.tasks(ctx.root)]
        metrics = summarise_runs(ctx.data, runs, self.params)
        ctx.write_json(METRICS_FILE, metrics, indent=1)
        write_curves(runs, ctx.output(CURVES_PNG))
        return {}

    def verify(self, root: Path) -> None:
        path = Path(root) / METRICS_FILE
        if not path.exists():
            raise CheckFailed(f"{METRICS_FILE} missing after the validate stage")


def _success_rate(data, episodes, flat, lens) -> float:
    """SR of greedy trajectories (a learning-curve point): final viewpoint within 3 m of the goal."""
    g = data.graphs
    ends = flat[np.cumsum(lens) - 1]
    goals = np.array([g.node(e.scan, e.path[-1]) for e in episodes])
    return float(np.mean(g.dist(ends, goals) < SUCCESS_M)) if len(episodes) else float("nan")
