"""Does the generated data help? The validate stage's results (``validate/metrics.json``).

A table shaped like KED's Table 1 (val seen / val unseen: TL, NE, SR, SPL, means over seeds with
95% bootstrap intervals), the paired differences S+G - S and S+G - S+B, the sanity rows, the
updates to the selected (best val_seen SPL) checkpoint per agent and condition, the curves of
val_seen and val_unseen over updates, and one plain sentence per agent. Absent until ``make validate`` has run.
"""
from __future__ import annotations

import numpy as np

from schemas.errors import read_json
from stages.qa.builder import Report, section, table
PAPERS = {"envdrop": "KED Table 1, RCM* 53.8 / 50.7 seen, 46.2 / 42.5 unseen -> +KED 64.2 / 61.4, 48.6 / 44.5",
          "vlnbert": "KED Table 1, VLN-BERT* 70.7 / 65.9 seen, 61.4 / 55.6 unseen -> +KED 75.6 / 70.9, 64.9 / 58.1",
          "cnngru": "paper 000 Tables 1-3, 78 / 73 seen, 63 / 57 unseen",
          "kimnet": "KIM-Net Table 1, 69 / 64 seen, 46 / 39 unseen",
          "ssr": "SSR Table 1 (object goals in AI2-THOR, unseen) 55.9 / 19.5, L>=5 49.5 / 19.1; without DONE 76.6 / 42.6"}
"""The papers' own R2R numbers (SR / SPL, %), for scale (their features and houses are not ours)."""


def _cell(iv: dict, rate: bool) -> str:
    k = 100.0 if rate else 1.0
    return f"{k * iv['mean']:.1f} [{k * iv['lo']:.1f}, {k * iv['hi']:.1f}]"


def build(r: Report) -> dict:
    path = r.data.ds.validate_metrics_path
    if not path.is_file():
        return section("validation", "Validation: agents trained with and without the generated data",
                       absent="Not run: `make validate` trains the agents (S, S+B, S+G) and writes this section.")
    m = read_json(path)
    r.metrics["validation"] = {"verdict": m["verdict"], "differences": m["differences"],
                               "means": {a: {c: {s: {k: v["mean"] for k, v in e["splits"][s]["mean"].items()}
                                                 for s in e["splits"]} for c, e in conds.items()}
                                         for a, conds in m["results"].items()},
                               "updates_to_best": {a: {c: e.get("updates_to_best") for c, e in conds.items()}
                                                   for a, conds in m["results"].items()}}
    cols = [("TL", False), ("NE", False), ("SR", True), ("SPL", True)]
    headers = ["agent", "paper", "condition", "seeds", "updates"] + [f"{s} {k}" for s in ("seen", "unseen") for k, _ in cols]
    rows, ablation_rows = [], []
    for agent, conds in m["results"].items():
        for cond, e in conds.items():
            cells = [_cell(e["splits"][s]["mean"][k], rate) for s in ("val_seen", "val_unseen") for k, rate in cols]
            if "@" in agent:
                d = m["differences"][agent].get(f"ablated - full ({cond})", {}).get("val_unseen")
                ablation_rows.append([agent.partition("@")[0], e.get("switch", ""), e.get("kind", "trained"), cond,
                                      len(e["seeds"]), cells[6], cells[7],
                                      _cell(d["SR"], True) if d else "-", f"{d['SR']['p']:.3f}" if d else "-"])
            else:
                rows.append([agent, e.get("paper", agent), cond, len(e["seeds"]), e["updates"]] + cells)
    for name, splits in m["sanity"].items():
        rows.append([name.replace("_", " "), "-", "-", "-", "-"]
                    + [_cell(splits[s][k], rate) for s in ("val_seen", "val_unseen") for k, rate in cols])
    main = table(headers, rows, "Means over seeds with 95% intervals (hierarchical bootstrap: seeds, then houses as "
                 "clusters); TL and NE in metres, SR and SPL in %. The papers' own R2R numbers, for scale: "
                 + "; ".join(f"{a}: {t}" for a, t in PAPERS.items() if a in m["results"]) + ".")
    ablations = table(["agent", "switch", "kind", "condition", "seeds", "unseen SR", "unseen SPL",
                       "ablated - full SR (points)", "p"], ablation_rows,
                      "Each agent without its key idea: trained with the switch, or (inference) the full agent's "
                      "weights scored with it; the difference is paired on the val_unseen episodes.")
    drows = []
    for agent, pairs in m["differences"].items():
        if "@" in agent:
            continue
        for pair, splits in pairs.items():
            for split, d in splits.items():
                drows.append([agent, pair, split, _cell(d["SR"], True), f"{d['SR']['p']:.3f}",
                              _cell(d["SPL"], True), _cell(d["NE"], False)])
    diffs = table(["agent", "difference", "split", "SR (points)", "SR p", "SPL (points)", "NE (m)"], drows,
                  "Paired differences: the same evaluation episodes, houses resampled jointly for both conditions.")
    sel_rows = []
    for agent, conds in m["results"].items():
        for cond, e in conds.items():
            best = [b for b in e.get("updates_to_best", []) if b is not None]
            if "@" in agent or not best:
                continue
            ran = e.get("updates_run", [])
            sel_rows.append([agent, cond, e.get("schedule") or "-", e["updates"], f"{np.mean(best):.0f}",
                             ", ".join(str(b) for b in best), ", ".join(str(n) for n in ran)])
    selection = table(["agent", "condition", "schedule", "cap", "updates to best (mean)", "per seed", "updates run"],
                      sel_rows, "Training to the plateau: each run keeps the checkpoint with the best SPL on a fixed "
                      "val_seen subset (never val_unseen) and stops after validation.patience evaluations without a "
                      "better one, or at the cap; the tables above score the restored checkpoint.")
    og_rows = []
    for agent, conds in m["results"].items():
        for cond, e in conds.items():
            if e.get("task") != "objectgoal":
                continue
            u = e["splits"]["val_unseen"]
            l5 = u.get("subset_L5", {})
            rnd = e.get("random_actions", {})
            og_rows.append([agent, cond, len(e["seeds"])] + [_cell(u["mean"][k], True) for k in (
                "SR", "SPL", "SPL_actions", "SR_3m", "SR_without_DONE", "SPL_without_DONE")]
                + [f"{100 * l5.get('SR', float('nan')):.1f} / {100 * l5.get('SPL', float('nan')):.1f}",
                   f"{100 * rnd.get('SR', float('nan')):.1f}"])
    objectgoal = table(["agent", "condition", "seeds", "SR", "SPL (m)", "SPL (actions)", "SR at 3 m", "SR without DONE",
                        "SPL without DONE", "L>=5 SR / SPL", "random SR"], og_rows,
                       "Object-goal episodes in the held-out houses (docs/validation.md section 4): success is STOP at a "
                       "viewpoint within 1.5 m that sees the goal, facing it; SPL in metres and in SSR's action counts; "
                       "at 3 m; without DONE (the environment stops the agent on success, SSR's Table 2); the L>=5 "
                       "subset (at least 5 optimal actions, means over seeds); a uniform random policy.")
    images = []
    png = r.data.ds.validate_curves_path
    if png.is_file():
        images.append(r.plot("validation_curves", png.read_bytes(),
                             "IL loss per decision (running mean), and SR and SPL on the evaluation subsets of "
                             "val_seen (solid) and val_unseen (dashed) over updates, per condition and seed; a star "
                             "marks the checkpoint selected on val_seen SPL."))
    notes = list(m["verdict"].values()) + m.get("notes", [])
    return section("validation", "Validation: agents trained with and without the generated data",
                   notes=notes, tables=[main, diffs] + ([selection] if sel_rows else []) + ([ablations] if ablation_rows else [])
                   + ([objectgoal] if og_rows else []), images=images)
