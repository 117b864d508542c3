"""The validation runs gathered: means with 95% intervals, paired differences, sanity rows.

Per (agent, condition, split): every metric's mean over seeds with a hierarchical bootstrap
interval (seeds, then houses as clusters) and the seed-only t interval. Per agent and split:
the paired differences S+G - S, S+G - S+B and those of the controls (``PAIRS``; houses resampled
jointly for both conditions), with bootstrap p. An ablation (``<agent>@<setting>=<value>``, trained, or scored at inference
on the full agent's weights) is a row of its own and is compared with the full agent on the
same condition ("ablated - full"). The verdict sentence says whether S+G beat S on val_unseen
by intervals that exclude 0 (docs/validation.md section 5). Each entry also lists its runs'
updates to the selected checkpoint (``updates_to_best``) and updates trained (``updates_run``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.layout import Dataset
from stages.nav.metrics import METRICS, hierarchical_bootstrap, paired_difference, seed_t_interval

SPLITS = ("val_seen", "val_unseen")
PAIRS = (("S+G", "S"), ("S+G", "S+B"), ("S+B", "S"), ("S+Gf", "S+G"), ("S+Gf", "S"),
         # The controls (docs/validation.md section 5): the positive control (what half the train
         # houses add), a perfect dreamer, perfect language, and the amount at S+B's size.
         ("S", "S-R"), ("S+T", "S+G"), ("S+Go", "S+G"), ("S+Gs", "S+B"), ("S+G", "S+Gs"))


def _metrics(run: dict, split: str) -> list[str]:
    """The per-episode metrics a run scored (R2R's METRICS, or the object-goal ones)."""
    return list(run["splits"][split]["scores"])


def _stack(runs: list[dict], split: str, metric: str) -> np.ndarray:
    return np.array([r["splits"][split]["scores"][metric] for r in runs], dtype=np.float64)


def with_inference_variants(runs: list[dict]) -> list[dict]:
    """The runs, and per inference switch of a run a copy scored with it (agent ``a@switch``)."""
    out = []
    for r in runs:
        out.append({**r, "kind": "trained"})
        for sw, splits in r.get("inference", {}).items():
            out.append({**r, "agent": f"{r['agent']}@{sw}", "switch": sw, "splits": splits, "kind": "inference"})
    return out


def summarise_runs(ds: Dataset, runs: list[dict], params) -> dict:
    """``validate/metrics.json``: see the module docstring."""
    from stages.nav.agents import PAPER

    n_boot = params.bootstrap
    runs = with_inference_variants(runs)
    table: dict = {}
    for r in runs:
        table.setdefault(r["agent"], {}).setdefault(r["condition"], []).append(r)
    results: dict = {}
    differences: dict = {}
    for agent, by_cond in table.items():
        results[agent] = {}
        for cond, rs in by_cond.items():
            rs = sorted(rs, key=lambda r: r["seed"])
            base = rs[0].get("base_agent", agent)
            entry = {"paper": PAPER.get(base, base), "switch": rs[0].get("switch", ""), "kind": rs[0]["kind"],
                     "seeds": [r["seed"] for r in rs], "updates": rs[0]["updates"],
                     "train_episodes": rs[0]["train_episodes"], "pool_episodes": rs[0]["pool_episodes"],
                     "parameters": rs[0]["parameters"],
                     "updates_to_best": [r.get("updates_to_best") for r in rs],
                     "updates_run": [r.get("updates_run", r["updates"]) for r in rs],
                     "schedule": rs[0].get("schedule"),
                     "train_seconds": [r["seconds"]["train"] for r in rs], "splits": {}}
            entry["task"] = rs[0].get("task", "instructions")
            for split in SPLITS:
                houses = rs[0]["splits"][split]["houses"]
                metrics = _metrics(rs[0], split)
                entry["splits"][split] = {
                    "episodes": len(houses),
                    "per_seed": {m: [r["splits"][split]["summary"][m] for r in rs] for m in metrics},
                    "mean": {m: hierarchical_bootstrap(_stack(rs, split, m), houses, n_boot).as_dict() for m in metrics},
                    "seed_t": {m: seed_t_interval([r["splits"][split]["summary"][m] for r in rs]).as_dict()
                               for m in metrics},
                }
                if entry["task"] == "objectgoal":  # the L >= 5 subset and the random policy: means only
                    entry["splits"][split]["subset_L5"] = {
                        m: float(np.mean([r["splits"][split]["summary"][f"{m}_L5"] for r in rs]))
                        for m in ("SR", "SPL", "SPL_actions")}
                    if "random_actions" in rs[0]:
                        entry["random_actions"] = rs[0]["random_actions"]
            results[agent][cond] = entry
        differences[agent] = {}
        base = agent.partition("@")[0]
        if base != agent:  # an ablation: against the full agent, condition by condition
            pairs = [(f"ablated - full ({c})", rs, table[base][c]) for c, rs in by_cond.items()
                     if c in table.get(base, {})]
        else:
            pairs = [(f"{a} - {b}", by_cond[a], by_cond[b]) for a, b in PAIRS if a in by_cond and b in by_cond]
        for name, ra, rb in pairs:
            differences[agent][name] = {
                split: {m: paired_difference(_stack(ra, split, m), _stack(rb, split, m),
                                             ra[0]["splits"][split]["houses"], n_boot).as_dict()
                        for m in ("SR", "SPL", "NE", "nDTW") if m in _metrics(ra[0], split)}
                for split in SPLITS}
    return {"results": results, "differences": differences, "sanity": sanity_rows(ds, params),
            "verdict": verdict({a: d for a, d in differences.items() if "@" not in a}),
            "notes": ["The recurrent VLN-BERT is trained from scratch (no PREVALENT / OSCAR pre-training): "
                      "the largest deviation from the paper's agent.",
                      "EnvDrop and VLN-BERT use EnvDrop's reward (VLN-BERT's nDTW-shaped reward is not built).",
                      "The seed agents are small re-implementations on this dataset's features (a CLIP-like "
                      "encoder, detections from the instance panoramas): their papers' numbers come from "
                      "R2R with ResNet / Faster R-CNN / YOLO features and are quoted for scale, not as targets."]}


def sanity_rows(ds: Dataset, params) -> dict:
    """Random walk (the R2R paper's) and stop-at-start on both splits."""
    from stages.nav.baselines import random_walk_predictions, stop_predictions
    from stages.nav.data import split_val_seen
    from stages.nav.envdata import EnvData
    from stages.nav.env import r2r_episodes
    from stages.nav.evaluate import R2REvaluation

    _, val_seen = split_val_seen(ds.episodes("train"), params.val_seen_paths)
    splits = {"val_seen": val_seen, "val_unseen": ds.episodes("heldout")}
    out: dict = {"random_walk": {}, "stop_at_start": {}}
    for split, eps in splits.items():
        data = EnvData.from_dataset(ds, sorted({e.scan for e in eps}), encoder=None)
        ev = R2REvaluation(eps, data.graphs)
        nav = r2r_episodes(eps)
        for name, preds in (("random_walk", random_walk_predictions(data, nav)), ("stop_at_start", stop_predictions(nav))):
            res = ev.score(preds)
            out[name][split] = {m: hierarchical_bootstrap(res.scores[m], res.houses, params.bootstrap).as_dict()
                                for m in METRICS}
    return out


def verdict(differences: dict) -> dict[str, str]:
    """One plain sentence per agent: did S+G beat S on val_unseen, by how much?"""
    out = {}
    for agent, pairs in differences.items():
        d = pairs.get("S+G - S", {}).get("val_unseen")
        if d is None:
            out[agent] = f"{agent}: S and S+G were not both run, so there is no verdict."
            continue
        sr, spl = d["SR"], d["SPL"]
        helped = sr["lo"] > 0 and spl["lo"] > 0
        hurt = sr["hi"] < 0 and spl["hi"] < 0
        size = (f"SR {100 * sr['mean']:+.1f} points [{100 * sr['lo']:+.1f}, {100 * sr['hi']:+.1f}], "
                f"SPL {100 * spl['mean']:+.1f} [{100 * spl['lo']:+.1f}, {100 * spl['hi']:+.1f}]")
        if helped:
            out[agent] = f"{agent}: the generated data helped on val_unseen at this size: {size}."
        elif hurt:
            out[agent] = f"{agent}: the generated data hurt on val_unseen at this size: {size}."
        elif sr["lo"] <= 0 <= sr["hi"] and spl["lo"] <= 0 <= spl["hi"]:
            out[agent] = (f"{agent}: no clear effect of the generated data on val_unseen at this size "
                          f"(both 95% intervals include 0): {size}.")
        else:
            out[agent] = (f"{agent}: mixed evidence on val_unseen at this size (one of the two 95% intervals "
                          f"excludes 0, the other does not): {size}.")
    return out


def _point(e: dict, split: str, metric: str) -> float:
    """A curve point's value (runs before selection recorded SR alone, as a float)."""
    v = e.get(split)
    if isinstance(v, dict):
        return v.get(metric, float("nan"))
    return v if metric == "SR" and v is not None else float("nan")


def write_curves(runs: list[dict], path: Path) -> None:
    """Per agent: the IL loss per decision, and val_seen (solid) and val_unseen (dashed) SR and
    SPL on the evaluation subsets over updates, one colour per condition, the selected checkpoint
    of each run marked; the seen/unseen gap is the distance between a colour's two lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    agents = sorted({r["agent"] for r in runs if "@" not in r["agent"]})  # ablations: in the tables
    fig, axes = plt.subplots(len(agents), 3, figsize=(14, 3.2 * len(agents)), squeeze=False)
    colours = {"S": "tab:blue", "S+B": "tab:orange", "S+G": "tab:green", "S+Gf": "tab:red"}
    others = ["tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
    for i, c in enumerate(sorted({r["condition"] for r in runs} - set(colours))):  # any other condition
        colours[c] = others[i % len(others)]
    for row, agent in zip(axes, agents):
        for r in sorted((r for r in runs if r["agent"] == agent), key=lambda r: (r["condition"], r["seed"])):
            c = r["curves"]
            colour = colours[r["condition"]]
            first = r["seed"] == min(x["seed"] for x in runs if x["agent"] == agent and x["condition"] == r["condition"])
            loss = np.asarray(c["il_loss"])
            if len(loss):
                k = max(1, len(loss) // 50)  # a running mean, so that the trend shows through the batch noise
                smooth = np.convolve(loss, np.ones(k) / k, mode="valid")
                row[0].plot(np.asarray(c["update"])[k - 1:], smooth, color=colour, alpha=0.7,
                            label=r["condition"] if first else None)
            if not c["evals"]:
                continue
            x = [e["update"] for e in c["evals"]]
            for ax, metric in ((row[1], "SR"), (row[2], "SPL")):
                for split, style in (("val_seen", "-"), ("val_unseen", "--")):
                    ax.plot(x, [100 * _point(e, split, metric) for e in c["evals"]], style, color=colour, alpha=0.7,
                            marker="o", ms=2.5, label=f"{r['condition']} {split.removeprefix('val_')}" if first else None)
                best = c.get("updates_to_best")
                if best is not None:
                    e = next((e for e in c["evals"] if e["update"] == best), None)
                    if e is not None:
                        ax.plot([best], [100 * _point(e, "val_seen", metric)], "*", color=colour, ms=9)
        row[0].set_title(f"{agent}: IL loss per decision")
        row[1].set_title(f"{agent}: SR (%), seen solid, unseen dashed")
        row[2].set_title(f"{agent}: SPL (%); * the selected checkpoint")
        for ax in row:
            ax.set_xlabel("update")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
