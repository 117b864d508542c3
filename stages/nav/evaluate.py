"""The R2R evaluation of a prediction file against a split of a dataset (``envdream evaluate``).

Prediction files are the R2R leaderboard format, a JSON list of
``{"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint, heading, elevation], ...]}``, one per
instruction of the split (``k`` = 0 .. len(instructions) - 1). DUET writes its trajectories as
lists of viewpoint lists (one per decision, ``[[vp], [vp, vp2], ...]``) and some tools as flat
viewpoint lists; ``flatten_trajectory`` reads all three.

Everything is checked before anything is scored: an unknown, repeated or missing instruction, a
viewpoint that is not an included viewpoint of the episode's house, a trajectory that does not
start at the episode's start or moves between viewpoints that are not joined by an edge, and
malformed JSON stop with a ``DataError`` naming the file, the record (its ``instr_id``) and
the field. The upstream evaluators assert on the same conditions (or fail on a KeyError).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Real
from pathlib import Path

import numpy as np

from schemas.errors import DataError, read_json
from schemas.layout import Dataset
from schemas.r2r import R2REpisode
from stages.nav.graphs import NavGraphs
from stages.nav.metrics import (METRICS, RATES, Interval, MetricOptions, hierarchical_bootstrap, score_paths,
                                     summarise)


class TrajectoryFormatError(ValueError):
    """A trajectory entry that is none of the accepted forms (``args[0]`` names the entry)."""


_NUMBERS = (float, int)


def _is_number(x) -> bool:
    return type(x) in _NUMBERS or (isinstance(x, Real) and not isinstance(x, bool))


def flatten_trajectory(trajectory: Sequence, fmt: str = "auto") -> list[str]:
    """The viewpoints of a trajectory, in order.

    ``r2r``: entries ``[vp, heading, elevation]`` (Matterport3DSimulator, EnvDrop, VLN-BERT);
    ``duet``: entries are lists of viewpoints walked in one decision (DUET, ETP);
    ``auto`` accepts either, and plain viewpoint strings, entry by entry.
    """
    if fmt != "duet":
        # The common case in one comprehension: every entry [vp, heading, elevation].
        fast = [e[0] for e in trajectory
                if type(e) is list and len(e) == 3 and type(e[0]) is str and type(e[1]) in _NUMBERS
                and type(e[2]) in _NUMBERS and math.isfinite(e[1]) and math.isfinite(e[2])]
        if len(fast) == len(trajectory):
            return fast
    out: list[str] = []
    for k, entry in enumerate(trajectory):
        if isinstance(entry, str) and fmt == "auto":
            out.append(entry)
            continue
        if not isinstance(entry, (list, tuple)) or not entry or not isinstance(entry[0], str):
            raise TrajectoryFormatError(k, "expected [viewpoint, heading, elevation] or a list of viewpoints")
        rest = entry[1:]
        if fmt in ("r2r", "auto") and all(_is_number(x) for x in rest):
            if fmt == "r2r" and len(entry) != 3:
                raise TrajectoryFormatError(k, f"expected [viewpoint, heading, elevation], got {len(entry)} values")
            if not all(math.isfinite(x) for x in rest):
                raise TrajectoryFormatError(k, "heading or elevation is NaN or infinite")
            out.append(entry[0])
        elif fmt in ("duet", "auto") and all(isinstance(x, str) for x in rest):
            out.extend(entry)
        else:
            raise TrajectoryFormatError(k, "expected [viewpoint, heading, elevation] or a list of viewpoints")
    return out


@dataclass
class EvaluationResult:
    """Per-episode scores in the split's order and their summary."""

    instr_ids: list[str]
    houses: list[str]
    scores: dict[str, np.ndarray]
    options: MetricOptions
    summary: dict[str, float] = field(init=False)

    def __post_init__(self):
        self.summary = summarise(self.scores)

    def intervals(self, n_boot: int = 10_000, seed: int = 0) -> dict[str, Interval]:
        """95% intervals of each metric with houses resampled as clusters."""
        return {m: hierarchical_bootstrap(self.scores[m], self.houses, n_boot=n_boot, seed=seed) for m in METRICS}

    def per_house(self) -> dict[str, dict[str, float]]:
        houses = np.asarray(self.houses)
        return {h: {"episodes": int((houses == h).sum()),
                    **{m: float(self.scores[m][houses == h].mean()) for m in METRICS}}
                for h in sorted(set(self.houses))}


class R2REvaluation:
    """The reference paths of one split, ready to score prediction files against."""

    def __init__(self, episodes: Sequence[R2REpisode], graphs: NavGraphs, file: str | Path = "<episodes>"):
        self.file = str(file)
        self.graphs = graphs
        if episodes and all(len(e.path) == 1 and e.distance is None for e in episodes):
            raise DataError(file, "-", "path", "the split has no reference paths (only start viewpoints, as R2R's "
                            "test split; that one is scored by the leaderboard server)")
        self.instr_ids: list[str] = []
        self.houses: list[str] = []
        ref: list[np.ndarray] = []
        for i, ep in enumerate(episodes):
            record = f"{i} (path_id {ep.path_id})"
            if not graphs.has_scan(ep.scan):
                raise DataError(file, record, "scan", f"no connectivity for scan {ep.scan!r}")
            index = graphs.local_index(ep.scan)
            for k, vp in enumerate(ep.path):
                if vp not in index:
                    raise DataError(file, record, f"path[{k}]", f"{vp!r} is not an included viewpoint of {ep.scan}")
            nodes = graphs.nodes(ep.scan, ep.path)
            bad = np.flatnonzero(~graphs.adjacent(nodes[:-1], nodes[1:]))
            if len(bad):
                k = int(bad[0]) + 1
                raise DataError(file, record, f"path[{k}]", f"{ep.path[k - 1]!r} -> {ep.path[k]!r} is not an edge")
            for k in range(len(ep.instructions)):
                self.instr_ids.append(f"{ep.path_id}_{k}")
                self.houses.append(ep.scan)
                ref.append(nodes)
        self.row = {iid: r for r, iid in enumerate(self.instr_ids)}
        if len(self.row) != len(self.instr_ids):
            dup = next(i for i in self.instr_ids if self.instr_ids.count(i) > 1)
            raise DataError(file, dup, "path_id", "two episodes share a path_id")
        self.ref_len = np.array([len(r) for r in ref], dtype=np.int64)
        self.ref_flat = np.concatenate(ref) if ref else np.zeros(0, dtype=np.int64)
        self._starts = self.ref_flat[np.concatenate([[0], np.cumsum(self.ref_len)[:-1]])] if ref else self.ref_flat
        self._scan_of_row = [graphs.scan_index[h] for h in self.houses]

    @classmethod
    def from_dataset(cls, dataset: Dataset, split: str) -> "R2REvaluation":
        path = dataset.r2r_path(split)
        if not path.exists():
            raise DataError(path, "-", None, f"no annotations for split {split!r} "
                            f"(found: {', '.join(sorted(p.stem[4:] for p in dataset.annotations_dir.glob('R2R_*.json'))) or 'none'})")
        episodes = dataset.episodes(split)
        graphs = NavGraphs.from_dataset(dataset, {e.scan for e in episodes})
        return cls(episodes, graphs, file=path)

    def __len__(self) -> int:
        return len(self.instr_ids)

    # -- predictions ---------------------------------------------------------------------------

    def parse(self, records: object, file: str | Path = "<predictions>", fmt: str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """(flat global nodes, lengths) of the predicted trajectories in the split's order."""
        if not isinstance(records, list):
            raise DataError(file, "-", None, "expected a JSON list of {instr_id, trajectory} records")
        seen = np.zeros(len(self.instr_ids), dtype=bool)
        rec_row: list[int] = []
        rec_len: list[int] = []
        local: list[int] = []
        g = self.graphs
        for i, rec in enumerate(records):
            if not isinstance(rec, dict):
                raise DataError(file, i, None, "expected an object {instr_id, trajectory}")
            iid = rec.get("instr_id")
            if iid is None:
                raise DataError(file, i, "instr_id", "missing")
            iid = str(iid)
            row = self.row.get(iid)
            if row is None:
                raise DataError(file, iid, "instr_id", f"unknown instruction: not in {Path(self.file).name}")
            if seen[row]:
                raise DataError(file, iid, "instr_id", "listed twice")
            seen[row] = True
            t = rec.get("trajectory")
            if not isinstance(t, list) or not t:
                raise DataError(file, iid, "trajectory", "missing or empty")
            try:
                vps = flatten_trajectory(t, fmt)
            except TrajectoryFormatError as exc:
                raise DataError(file, iid, f"trajectory[{exc.args[0]}]", exc.args[1]) from None
            scan = self.houses[row]
            index = g.local_index(scan)
            try:
                local.extend([index[v] for v in vps])
            except (KeyError, TypeError):
                k = next(k for k, v in enumerate(vps) if not isinstance(v, str) or v not in index)
                raise DataError(file, iid, f"trajectory[{k}]",
                                f"{vps[k]!r} is not an included viewpoint of scan {scan}") from None
            rec_row.append(row)
            rec_len.append(len(vps))
        if not seen.all():
            missing = np.flatnonzero(~seen)
            raise DataError(file, self.instr_ids[int(missing[0])], "instr_id", f"no prediction for this instruction "
                            f"({len(missing)} of {len(self.instr_ids)} instructions have none)")
        # Records in file order -> trajectories in the split's order (a ragged gather).
        rec_row_a = np.asarray(rec_row, dtype=np.int64)
        rec_len_a = np.asarray(rec_len, dtype=np.int64)
        rec_start = np.concatenate([[0], np.cumsum(rec_len_a)[:-1]])
        order = np.argsort(rec_row_a)
        lengths = rec_len_a[order]
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        src = np.repeat(rec_start[order] - starts, lengths) + np.arange(int(lengths.sum()))
        base = g.node_offset[np.asarray(self._scan_of_row, dtype=np.int64)]
        flat = np.asarray(local, dtype=np.int64)[src] + np.repeat(base, lengths)
        bad = np.flatnonzero(flat[starts] != self._starts)
        if len(bad):
            r = int(bad[0])
            raise DataError(file, self.instr_ids[r], "trajectory[0]", f"starts at {g.vp_ids[int(flat[starts[r]])]!r}, "
                            f"the episode starts at {g.vp_ids[int(self._starts[r])]!r}")
        a, b = flat[:-1], flat[1:]
        inner = np.ones(len(flat) - 1 if len(flat) else 0, dtype=bool)
        inner[(starts[1:] - 1)] = False  # pairs that straddle two trajectories
        moved = np.flatnonzero(inner & (a != b))
        jumps = moved[~g.adjacent(a[moved], b[moved])]
        if len(jumps):
            pos = int(jumps[0])
            r = int(np.searchsorted(starts, pos, side="right") - 1)
            k = pos - int(starts[r]) + 1
            raise DataError(file, self.instr_ids[r], f"trajectory[{k}]", f"{g.vp_ids[int(flat[pos])]!r} -> "
                            f"{g.vp_ids[int(flat[pos + 1])]!r} jumps between viewpoints that no edge of the "
                            "navigation graph joins")
        return flat, lengths

    def score_arrays(self, flat: np.ndarray, lengths: np.ndarray,
                     options: MetricOptions = MetricOptions()) -> EvaluationResult:
        scores = score_paths(self.graphs, flat, lengths, self.ref_flat, self.ref_len, options)
        return EvaluationResult(self.instr_ids, self.houses, scores, options)

    def score(self, records: object, file: str | Path = "<predictions>", options: MetricOptions = MetricOptions(),
              fmt: str = "auto") -> EvaluationResult:
        return self.score_arrays(*self.parse(records, file, fmt), options)

    def score_file(self, path: str | Path, options: MetricOptions = MetricOptions(), fmt: str = "auto") -> EvaluationResult:
        return self.score(read_json(path), path, options, fmt)


# -- the table ----------------------------------------------------------------------------------

def _shown(metric: str, value: float) -> float:
    return 100.0 * value if metric in RATES else value


def format_table(result: EvaluationResult, title: str, intervals: dict[str, Interval] | None = None) -> str:
    """The metrics as trainers print them: TL and NE in metres, the rates in percent."""
    head = "".join(f"{m + (' (m)' if m not in RATES else ' (%)'):>10}" for m in METRICS)
    row = "".join(f"{_shown(m, result.summary[m]):>10.2f}" for m in METRICS)
    lines = [title, f"{'':<10}{head}", f"{'mean':<10}{row}"]
    if intervals:
        lo = "".join(f"{_shown(m, intervals[m].lo):>10.2f}" for m in METRICS)
        hi = "".join(f"{_shown(m, intervals[m].hi):>10.2f}" for m in METRICS)
        lines += [f"{'95% lo':<10}{lo}", f"{'95% hi':<10}{hi}",
                  "(95% intervals: bootstrap over houses as clusters)"]
    return "\n".join(lines)


def result_json(result: EvaluationResult, intervals: dict[str, Interval], **context) -> dict:
    return {**context, "episodes": len(result.instr_ids), "houses": len(set(result.houses)),
            "options": result.options.as_dict(),
            "units": {m: ("percent" if m in RATES else "metres") for m in METRICS},
            "metrics": {m: _shown(m, result.summary[m]) for m in METRICS},
            "ci95": {m: {"lo": _shown(m, intervals[m].lo), "hi": _shown(m, intervals[m].hi)} for m in METRICS},
            "per_house": {h: {k: (_shown(k, v) if k in RATES else v) for k, v in row.items()}
                          for h, row in result.per_house().items()}}


def evaluate_file(dataset: str | Path, split: str, predictions: str | Path, json_out: str | Path | None = None,
                  options: MetricOptions = MetricOptions(), fmt: str = "auto") -> str:
    """Score ``predictions`` on ``split`` of ``dataset``; returns the table, writes JSON if asked.

    Every check runs before ``json_out`` is written, so a bad file leaves nothing behind.
    """
    from pipeline.files import atomic_write_json

    ds = Dataset(dataset)
    ev = R2REvaluation.from_dataset(ds, split)
    result = ev.score_file(predictions, options, fmt)
    intervals = result.intervals()
    title = (f"{Path(predictions).name} on {split}: {len(ev)} episodes in {len(set(ev.houses))} houses "
             f"({ds.root})")
    if json_out is not None:
        atomic_write_json(Path(json_out), result_json(result, intervals, dataset=str(ds.root), split=split,
                                                      predictions=str(predictions)))
    return format_table(result, title, intervals)
