"""Navigation metrics (docs/validation.md section 1) for many episodes at once, and their intervals.

Per episode, with d the shortest-path distance of the navigation graph, P = p_1..p_T the
predicted viewpoints, R = r_1..r_M the reference and g = r_M:

  TL    sum_t d(p_t, p_t+1)
  NE    d(p_T, g)
  SR    NE < 3 m (strict, as every trainer counts it)
  OSR   min_t d(p_t, g) < 3 m
  SPL   SR * L / max(L, TL, 0.01), L = d(r_1, g) (EnvDrop / VLN-BERT; ``spl_reference="path"``
        takes L = the length of R, as DUET does, which differs on R4R-style paths)
  nDTW  exp(-DTW(P, R) / (3 M)), DTW with steps (i-1, j), (i, j-1), (i-1, j-1), cost d(p_i, r_j)
  sDTW  SR * nDTW (DUET; ``sdtw_success="le"`` counts d(p_T, g) <= 3 m, as google's r4r does)
  CLS   PC * LS, PC = mean_r exp(-min_p d(r, p) / 3), EPL = PC * PL(R),
        LS = EPL / (EPL + |EPL - PL(P)|)

The arithmetic follows the upstream code operation by operation (sequential sums, the same
DTW recursion), so per-episode values agree with it to the rounding of the distances.
Every metric is computed for all episodes together: paths are padded to a common length with
their last viewpoint, which adds zero-length steps and changes no metric, so each quantity is
a few array operations instead of a Python loop per episode.

Aggregates are means over episodes (one per instruction). Intervals: a hierarchical bootstrap
that resamples training seeds, then houses as clusters (docs/validation.md section 5), and a paired
version for the difference between two conditions evaluated on the same episodes.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from stages.nav.graphs import NavGraphs

METRICS = ("TL", "NE", "SR", "OSR", "SPL", "nDTW", "sDTW", "CLS")
"""The metrics of the evaluation table, in the order trainers print them."""
RATES = frozenset({"SR", "OSR", "SPL", "nDTW", "sDTW", "CLS"})
"""Metrics that are fractions in [0, 1] (printed x100); TL and NE are metres."""


@dataclass(frozen=True)
class MetricOptions:
    """The conventions on which the community's evaluation code differs."""

    threshold: float = 3.0
    """Success radius d_th in metres (R2R's ``error_margin``); also nDTW's and CLS's scale."""
    spl_reference: Literal["shortest", "path"] = "shortest"
    """SPL's L: the shortest start-goal distance (EnvDrop, VLN-BERT, MP3DSim) or the length of
    the reference path (DUET; differs from the former on R4R's non-shortest paths)."""
    spl_floor: float = 0.01
    """Lower bound of SPL's denominator (EnvDrop's 0.01; Matterport3DSimulator's HEAD has 0)."""
    sdtw_success: Literal["sr", "le"] = "sr"
    """sDTW's success: ``sr`` = NE < threshold (DUET), ``le`` = NE <= threshold (google r4r)."""
    collapse_repeats: bool = True
    """Drop consecutive repeats of a viewpoint before scoring (turning in place in the 2017
    MP3DSim baselines' trajectories); changes DTW and ``steps`` only."""

    def as_dict(self) -> dict:
        return asdict(self)


# -- ragged paths ------------------------------------------------------------------------------

def offsets(lengths: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)


def collapse_repeats(flat: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ragged paths with consecutive duplicate nodes dropped (the first of a run is kept)."""
    flat = np.asarray(flat, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    start = np.zeros(len(flat), dtype=bool)
    start[offsets(lengths)[:-1][lengths > 0]] = True
    keep = start.copy()
    keep[1:] |= flat[1:] != flat[:-1]
    owner = np.repeat(np.arange(len(lengths)), lengths)
    return flat[keep], np.bincount(owner[keep], minlength=len(lengths)).astype(np.int64)


def pad_with_last(flat: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(E, max length) array of ragged paths, each padded with its own last node."""
    lengths = np.asarray(lengths, dtype=np.int64)
    if (lengths < 1).any():
        raise ValueError("every path needs at least one viewpoint")
    width = int(lengths.max(initial=1))
    start = offsets(lengths)[:-1]
    col = np.minimum(np.arange(width)[None, :], lengths[:, None] - 1)
    return np.asarray(flat, dtype=np.int64)[start[:, None] + col]


def _sequential_sum(columns: np.ndarray) -> np.ndarray:
    """Row sums added left to right, as ``total += x`` in the upstream loops."""
    total = np.zeros(columns.shape[0])
    for t in range(columns.shape[1]):
        total = total + columns[:, t]
    return total


# -- per-episode scores ------------------------------------------------------------------------

def score_paths(graphs: NavGraphs, pred_flat, pred_len, ref_flat, ref_len,
                options: MetricOptions = MetricOptions()) -> dict[str, np.ndarray]:
    """Per-episode metrics of predicted paths against reference paths (global node ids).

    Returns arrays of length E: the eight ``METRICS`` (rates as 0/1 or fractions), plus
    ``DTW``, ``oracle_error``, ``shortest`` (d(r_1, g)), ``ref_length`` (length of R) and
    ``steps`` (number of predicted moves before collapsing repeats).
    """
    pred_flat = np.asarray(pred_flat, dtype=np.int64)
    pred_len = np.asarray(pred_len, dtype=np.int64)
    ref_flat = np.asarray(ref_flat, dtype=np.int64)
    ref_len = np.asarray(ref_len, dtype=np.int64)
    steps = pred_len - 1
    if options.collapse_repeats:
        pred_flat, pred_len = collapse_repeats(pred_flat, pred_len)
    th = options.threshold
    P = pad_with_last(pred_flat, pred_len)  # (E, T)
    R = pad_with_last(ref_flat, ref_len)    # (E, M)
    E = len(P)
    rows = np.arange(E)
    goal = R[rows, ref_len - 1]

    pred_rows = graphs.row_base[P]          # gathers d(p, .) through row offsets
    ref_rows = graphs.row_base[R]
    step_len = graphs.dist_flat[pred_rows[:, :-1] + graphs.local[P[:, 1:]]]
    tl = _sequential_sum(step_len)
    ref_length = _sequential_sum(graphs.dist_flat[ref_rows[:, :-1] + graphs.local[R[:, 1:]]])
    to_goal = graphs.dist_flat[pred_rows + graphs.local[goal][:, None]]  # (E, T)
    ne = to_goal[rows, pred_len - 1]
    oracle = to_goal.min(axis=1)
    shortest = graphs.dist_flat[ref_rows[:, 0] + graphs.local[goal]]
    sr = (ne < th).astype(np.float64)
    osr = (oracle < th).astype(np.float64)
    L = shortest if options.spl_reference == "shortest" else ref_length
    with np.errstate(invalid="ignore"):  # 0 / 0 only with spl_floor 0 and start == goal, as upstream
        spl = sr * L / np.maximum(np.maximum(L, tl), options.spl_floor)

    cost = graphs.dist_flat[pred_rows[:, :, None] + graphs.local[R][:, None, :]]  # (E, T, M)
    dtw = _dtw(cost, pred_len, ref_len)
    ndtw = np.exp(-dtw / (th * ref_len))
    success = sr if options.sdtw_success == "sr" else (ne <= th).astype(np.float64)
    sdtw = success * ndtw

    nearest = cost.min(axis=1)  # (E, M): min over predicted nodes, per reference node
    ref_mask = np.arange(R.shape[1])[None, :] < ref_len[:, None]
    coverage = _sequential_sum(np.where(ref_mask, np.exp(-nearest / th), 0.0)) / ref_len
    expected = coverage * ref_length
    denom = expected + np.abs(expected - tl)
    # 0/0 only when the reference has no length and the agent did not move: a perfect match.
    with np.errstate(invalid="ignore", divide="ignore"):
        ls = np.where(denom > 0, expected / np.where(denom > 0, denom, 1.0), 1.0)
    cls = coverage * ls

    return {"TL": tl, "NE": ne, "SR": sr, "OSR": osr, "SPL": spl, "nDTW": ndtw, "sDTW": sdtw,
            "CLS": cls, "DTW": dtw, "oracle_error": oracle, "shortest": shortest,
            "ref_length": ref_length, "steps": steps.astype(np.float64)}


def _dtw(cost: np.ndarray, pred_len: np.ndarray, ref_len: np.ndarray) -> np.ndarray:
    """DTW(P, R) per episode: D[i, j] = cost[i-1, j-1] + min(D[i-1, j], D[i, j-1], D[i-1, j-1]),
    one row at a time for all episodes; padded cells lie beyond (T_e, M_e) and are never read."""
    E, T, M = cost.shape
    prev = np.full((E, M + 1), np.inf)
    prev[:, 0] = 0.0
    out = np.empty(E)
    done_at = pred_len  # D row i = T_e holds the answer at column M_e
    rows = np.arange(E)
    for i in range(1, T + 1):
        cur = np.full((E, M + 1), np.inf)
        diag_up = np.minimum(prev[:, 1:], prev[:, :-1])  # min(D[i-1, j], D[i-1, j-1])
        c = cost[:, i - 1, :]
        left = cur[:, 0]
        for j in range(1, M + 1):
            left = c[:, j - 1] + np.minimum(diag_up[:, j - 1], left)
            cur[:, j] = left
        hit = done_at == i
        out[hit] = cur[rows[hit], ref_len[hit]]
        prev = cur
    return out


def summarise(scores: dict[str, np.ndarray]) -> dict[str, float]:
    """Means over episodes of the table metrics (rates as fractions)."""
    return {m: float(np.mean(scores[m])) for m in METRICS}


# -- intervals ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Interval:
    mean: float
    lo: float
    hi: float
    p: float | None = None
    """Two-sided bootstrap p of a difference being 0 (paired differences only)."""

    def as_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


def _cluster_sums(values: np.ndarray, houses: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """(S, H) per-seed sums over each house's episodes and (H,) episode counts."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    _, label = np.unique(np.asarray(houses), return_inverse=True)
    if values.shape[1] != len(label):
        raise ValueError(f"{values.shape[1]} episodes but {len(label)} house labels")
    H = int(label.max(initial=-1)) + 1
    sums = np.stack([np.bincount(label, weights=v, minlength=H) for v in values])
    return sums, np.bincount(label, minlength=H).astype(np.float64)


def _replicates(sums: np.ndarray, counts: np.ndarray, house_w: np.ndarray, rng) -> np.ndarray:
    S = sums.shape[0]
    seed_w = rng.multinomial(S, np.full(S, 1.0 / S), size=len(house_w)).astype(np.float64)
    return ((seed_w @ sums) * house_w).sum(axis=1) / (S * (house_w @ counts))


def _house_weights(H: int, n_boot: int, rng) -> np.ndarray:
    return rng.multinomial(H, np.full(H, 1.0 / H), size=n_boot).astype(np.float64)


def hierarchical_bootstrap(values, houses: Sequence, n_boot: int = 10_000, level: float = 0.95,
                           seed: int = 0) -> Interval:
    """Mean of ``values`` (S seeds x E episodes, or E) with a percentile interval from
    resampling seeds, then houses as clusters (one house draw shared by all seeds of a
    replicate, since every seed is evaluated on the same episodes)."""
    sums, counts = _cluster_sums(values, houses)
    rng = np.random.default_rng(seed)
    reps = _replicates(sums, counts, _house_weights(len(counts), n_boot, rng), rng)
    lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2])
    return Interval(float(sums.sum() / (sums.shape[0] * counts.sum())), float(lo), float(hi))


def paired_difference(a, b, houses: Sequence, n_boot: int = 10_000, level: float = 0.95,
                      seed: int = 0) -> Interval:
    """mean(a) - mean(b) for two conditions scored on the same episodes (Sa x E and Sb x E).

    Houses are resampled jointly for both conditions (the pairing); seeds independently per
    condition (seed k of one condition is no more related to seed k of the other than to any
    other). ``p`` is the two-sided bootstrap p-value of no difference.
    """
    sa, counts = _cluster_sums(a, houses)
    sb, counts_b = _cluster_sums(b, houses)
    if not np.array_equal(counts, counts_b):
        raise ValueError("the two conditions must be scored on the same episodes")
    rng = np.random.default_rng(seed)
    w = _house_weights(len(counts), n_boot, rng)
    delta = _replicates(sa, counts, w, rng) - _replicates(sb, counts, w, rng)
    lo, hi = np.quantile(delta, [(1 - level) / 2, (1 + level) / 2])
    p = min(1.0, 2 * min(float(np.mean(delta <= 0)), float(np.mean(delta >= 0))))
    mean = sa.sum() / (sa.shape[0] * counts.sum()) - sb.sum() / (sb.shape[0] * counts.sum())
    return Interval(float(mean), float(lo), float(hi), p)


def seed_t_interval(per_seed_means: Sequence[float], level: float = 0.95) -> Interval:
    """mean +/- t_{(1+level)/2, n-1} s / sqrt(n) over seeds, as papers that report spread over
    seeds do (a zero-width interval for a single seed)."""
    from scipy import stats

    x = np.asarray(per_seed_means, dtype=np.float64)
    m = float(x.mean())
    if len(x) < 2:
        return Interval(m, m, m)
    half = float(stats.t.ppf((1 + level) / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return Interval(m, m - half, m + half)
