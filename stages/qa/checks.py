"""The export checks of the QA report, each passed or failed, read back from the files themselves.

A check whose inputs are absent is reported as such ("absent"), never as passed.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from schemas.connectivity import PROBE_SCAN, is_probe_graph
from schemas.layout import LAYOUT, Dataset
from schemas.views import N_VIEWS

PASSED, FAILED, ABSENT = "passed", "failed", "absent"


@dataclass
class Check:
    name: str
    status: str
    detail: str

    def as_dict(self) -> dict:
        return asdict(self)


def _status(bad: int) -> str:
    return PASSED if bad == 0 else FAILED


def path_checks(episodes_by_file: dict[str, list], graphs: dict) -> list[Check]:
    """Every path node included, consecutive nodes adjacent, paths shortest, distance matches."""
    if not episodes_by_file:
        return [Check(n, ABSENT, f"no {LAYOUT.r2r_path('<split>')}") for n in
                ("every path node included", "consecutive nodes adjacent", "paths shortest", "distance matches")]
    from schemas.r2r import DISTANCE_TOL

    counts = {"node": [], "edge": [], "shortest": [], "distance": []}
    total = 0
    for file, episodes in episodes_by_file.items():
        for ep in episodes:
            total += 1
            where = f"{file} path_id {ep.path_id}"
            g = graphs.get(ep.scan)
            if g is None or not all(vp in g.index for vp in ep.path):
                counts["node"].append(where)
                continue
            if not all(b in g.neighbors(a) for a, b in zip(ep.path[:-1], ep.path[1:])):
                counts["edge"].append(where)
                continue
            length = g.path_length(ep.path)
            if ep.distance is not None and abs(ep.distance - length) > DISTANCE_TOL:
                counts["distance"].append(where)
            if length > g.distances()[g.index[ep.path[0]], g.index[ep.path[-1]]] + 1e-3:
                counts["shortest"].append(where)

    def check(name: str, key: str) -> Check:
        bad = counts[key]
        detail = f"{total - len(bad)} of {total} paths" + (f"; first failure: {bad[0]}" if bad else "")
        return Check(name, _status(len(bad)), detail)

    return [check("every path node included", "node"), check("consecutive nodes adjacent", "edge"),
            check("paths shortest", "shortest"), check("distance matches", "distance")]


def feature_check(root: Path, graphs: dict, encoder: str) -> Check:
    """Every included viewpoint has a (36, D) row in the HDF5 file and a row in the TSV."""
    h5_path = Dataset(root).features_path(encoder)
    tsv_path = Dataset(root).features_path(encoder, "tsv")
    name = "every node has a feature row"
    if not h5_path.is_file():
        return Check(name, ABSENT, f"no {LAYOUT.features_path(encoder)}")
    import h5py

    wanted = {f"{s}_{vp}" for s, g in graphs.items() for vp in g.ids}
    with h5py.File(h5_path, "r") as h5:
        keys = set(h5.keys())
        bad_shape = [k for k in sorted(wanted & keys) if h5[k].shape[0] != N_VIEWS]
    tsv_keys = set()
    if tsv_path.is_file():
        with open(tsv_path, "r", encoding="ascii") as f:
            for line in f:
                scan, vp, _ = line.split("\t", 2)
                tsv_keys.add(f"{scan}_{vp}")
    missing = sorted(wanted - keys)
    missing_tsv = sorted(wanted - tsv_keys) if tsv_path.is_file() else ["(no TSV file)"]
    bad = len(missing) + len(missing_tsv) + len(bad_shape)
    detail = f"{len(wanted)} viewpoints; HDF5 misses {len(missing)}, TSV misses {len(missing_tsv)}, " \
             f"{len(bad_shape)} rows not {N_VIEWS} views"
    if missing or missing_tsv:
        detail += f"; first missing: {(missing or missing_tsv)[0]}"
    return Check(name, _status(bad), detail)


def scans_check(root: Path, scans: list[str], annotated: set[str]) -> Check:
    path = Dataset(root).scans_txt
    name = "every scan in scans.txt"
    if not path.is_file():
        return Check(name, ABSENT, f"no {LAYOUT.scans_txt}")
    # The export lists its probe graph too (the simulator loads every listed scan); not a house.
    probe = Dataset(root).connectivity_path(PROBE_SCAN)
    listed = [s for s in path.read_text().split() if s and not (s == PROBE_SCAN and is_probe_graph(probe))]
    missing = sorted((set(scans) | annotated) - set(listed))
    extra = sorted(set(listed) - set(scans))
    detail = f"{len(listed)} listed, {len(scans)} connectivity files"
    if missing:
        detail += f"; missing {missing[:3]}"
    if extra:
        detail += f"; listed without connectivity {extra[:3]}"
    return Check(name, _status(len(missing) + len(extra)), detail)


def usd_check(root: Path, scans: list[str], limit: int) -> Check:
    from stages.export.usd import validate_scene

    name = "USD valid"
    ds = Dataset(root)
    present = [s for s in scans if ds.scene_path(s).is_file()]
    if not present:
        return Check(name, ABSENT, f"no {LAYOUT.scene_path('*')}")
    chosen = present if limit <= 0 else present[:limit]
    errors = {}
    for s in chosen:
        errs = validate_scene(ds.scene_path(s))
        if errs:
            errors[s] = errs
    missing = len(scans) - len(present)
    detail = f"{len(chosen) - len(errors)} of {len(chosen)} scenes pass all UsdValidation validators"
    if missing:
        detail += f"; {missing} houses have no scene"
    if errors:
        s, errs = next(iter(errors.items()))
        detail += f"; {s}: {errs[0]}"
    return Check(name, _status(len(errors) + missing), detail)


def mcap_check(root: Path, full_reads: int) -> Check:
    """Every shard in shards/index.json opens with the indexed reader and holds its episodes."""
    from mcap.reader import make_reader

    from stages.export.mcap_shards import EPISODE_TOPIC, read_shard

    name = "MCAP readable"
    index_path = Dataset(root).shard_index_path
    if not index_path.is_file():
        return Check(name, ABSENT, f"no {LAYOUT.shard_index_path}")
    index = json.loads(index_path.read_text())
    problems = []
    for k, shard in enumerate(index["shards"]):
        path = Dataset(root).shards_dir / shard["file"]
        try:
            with open(path, "rb") as f:
                summary = make_reader(f).get_summary()
            if summary is None or summary.statistics is None or not summary.chunk_indexes:
                problems.append(f"{shard['file']}: no summary, statistics or chunk index")
                continue
            topic_of = {cid: ch.topic for cid, ch in summary.channels.items()}
            counts = {topic_of[c]: n for c, n in summary.statistics.channel_message_counts.items()}
            if counts.get(EPISODE_TOPIC, 0) != shard["episodes"]:
                problems.append(f"{shard['file']}: {counts.get(EPISODE_TOPIC, 0)} episodes, index says {shard['episodes']}")
                continue
            if k < full_reads and sum(1 for _ in read_shard(path)) != shard["episodes"]:
                problems.append(f"{shard['file']}: reading it back gives a different episode count")
        except Exception as exc:  # noqa: BLE001 - whatever a reader trips on, the check reports it
            problems.append(f"{shard['file']}: {type(exc).__name__}: {exc}")
    detail = f"{len(index['shards']) - len(problems)} of {len(index['shards'])} shards, {index['episodes']} episodes"
    if problems:
        detail += f"; {problems[0]}"
    return Check(name, _status(len(problems)), detail)


def candidates_check(root: Path, graphs: dict) -> Check:
    """The candidate file lists, for every included viewpoint, exactly its graph neighbours."""
    path = Dataset(root).candidates_path
    name = "candidate views match the graph"
    if not path.is_file():
        return Check(name, ABSENT, f"no {LAYOUT.candidates_path}")
    cands = json.loads(path.read_text())
    bad = []
    for s, g in graphs.items():
        for vp in g.ids:
            got = cands.get(f"{s}_{vp}")
            if got is None or set(got) != set(g.neighbors(vp)) or any(not 0 <= v[0] < N_VIEWS for v in got.values()):
                bad.append(f"{s}_{vp}")
    n = sum(g.n for g in graphs.values())
    return Check(name, _status(len(bad)), f"{n - len(bad)} of {n} viewpoints" + (f"; first: {bad[0]}" if bad else ""))
