"""The data flywheel (``filter`` stage): the follower's scores per round, kept counts, examples."""
from __future__ import annotations

import numpy as np

from schemas.errors import read_json
from stages.qa import report as html
from stages.qa.builder import Report, section, table


def build(r: Report) -> dict:
    path = r.data.ds.flywheel_scores_path
    title = "Data flywheel: generated instructions a trained follower can follow"
    if not path.is_file():
        return section("flywheel", title, absent="The filter stage has not run.")
    m = read_json(path)
    rounds = m.get("rounds", [])
    if not rounds:
        return section("flywheel", title, absent="filter.rounds is 0: every generated pair is kept (as KED).")
    r.metrics["flywheel"] = [{k: v for k, v in x.items() if not isinstance(v, list)} for x in rounds]
    rows = [[x["round"], x["pairs"], x["kept"], f"{100 * x['kept_fraction']:.1f}", f"{x['mean_ndtw']:.3f}",
             f"{x['mean_spl']:.3f}", f"{x['kept_mean_ndtw']:.3f}"] for x in rounds]
    rule = f"top {100 * m['keep_fraction']:.0f}% by nDTW" if m.get("keep_fraction") else f"nDTW >= {m['min_ndtw']}"
    counts = table(["round", "pairs", "kept", "kept %", "mean nDTW", "mean SPL", "kept mean nDTW"], rows,
                   f"Each round's EnvDrop follower follows every generated instruction; kept: {rule}.")
    img = r.plot("flywheel_ndtw", html.histogram({f"round {x['round']}": np.asarray(x["ndtw"]) for x in rounds},
                                                 "follower nDTW against the sampled path", "Scores per round",
                                                 refs={"threshold": m["min_ndtw"]} if not m.get("keep_fraction") else None),
                 "The follower's nDTW of every generated pair, per round.")
    last = rounds[-1]
    ndtw = np.asarray(last["ndtw"])
    order = np.argsort(-ndtw, kind="stable")
    examples = [["kept (best)", f"{ndtw[i]:.2f}", last["instructions"][i]] for i in order[:3]]
    examples += [["dropped (worst)", f"{ndtw[i]:.2f}", last["instructions"][i]] for i in order[::-1][:3]]
    ex = table(["", "nDTW", "instruction"], examples, f"Round {last['round']}: examples of kept and dropped pairs.")
    return section("flywheel", title, tables=[counts, ex], images=[img])
