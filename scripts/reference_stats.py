"""Compute Matterport3D's and R2R's reference figures for the QA report's realism section, once.

    .venv/bin/python scripts/reference_stats.py [--data ../shared/data] [--out data/reference/mp3d_r2r.json]

Reads the public files in ``shared/data`` (``shared/data/PROVENANCE.md``), which are not on a
user's machine, and writes the few numbers the QA report shows beside the run's
(``stages/qa/sections/realism.py``, whose functions compute both sides, so the two are measured
the same way):

- Matterport3D (``mp3d/connectivity/<scan>_connectivity.json`` for the 90 scans of ``scans.txt``):
  houses whose included viewpoints span more than 2 m of height, navigable edges (unobstructed,
  both ends included, each undirected edge once) whose ends differ by more than 0.5 m in z,
  viewpoints per house, mean degree, mean edge length; the region (room-type) codes of
  ``knowledge/matterport_metadata/region_labels.json``; the raw labels of ``category_mapping.tsv``.
- REVERIE (``reverie/bbox_by_scan/<scan>.json``): distinct raw object names over the distinct
  objects (objId per scan).
- R2R train (``r2r/R2R_train.json``): the share of instructions mentioning stairs or steps and
  each outdoor place (the word sets are in ``definitions``), vocabulary (at all 14,039 and at
  fixed sizes, means of 5 seeded subsets), path length and instruction length.

Each file's sha256 is checked against ``SHA256SUMS`` and recorded; a set of files (90
connectivity files, 90 REVERIE files) gets the sha256 of its ``sha256sum`` lines, which
``cd shared/data && LC_ALL=C sha256sum ./mp3d/connectivity/*_connectivity.json | sha256sum``
reproduces. Rerunning it writes the same bytes.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from schemas.r2r import load_r2r  # noqa: E402
from stages.lib.graphlib.graph import read_graph  # noqa: E402
from stages.qa.sections import realism as rs  # noqa: E402

SCRIPT = "scripts/reference_stats.py"
SEED = 0
UNLABELLED_REGIONS = ("-", "Z")
"""Region codes that are not a room type: "no label" and "junk"."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _listed(data: Path) -> dict[str, str]:
    """``SHA256SUMS``: relative path -> sha256 (empty when the file is absent)."""
    sums = data / "SHA256SUMS"
    out = {}
    if sums.is_file():
        for line in sums.read_text().splitlines():
            digest, _, name = line.partition("  ")
            out[name.removeprefix("./")] = digest
    return out


def _source(data: Path, listed: dict[str, str], files: list[Path], name: str | None = None) -> dict:
    """A source entry: one file's sha256, or the sha256 of a set's ``sha256sum`` lines."""
    lines = []
    for f in sorted(files, key=lambda p: str(p.relative_to(data)).encode()):
        rel = str(f.relative_to(data))
        digest = _sha256(f)
        if rel in listed and listed[rel] != digest:
            raise SystemExit(f"{f}: sha256 {digest} is not the {listed[rel]} SHA256SUMS lists")
        lines.append(f"{digest}  ./{rel}\n")
    if len(files) == 1:
        return {"file": str(files[0].relative_to(data)), "sha256": lines[0].split()[0]}
    return {"file": name, "files": len(files), "sha256": hashlib.sha256("".join(lines).encode()).hexdigest(),
            "sha256_of": "their sha256sum lines, sorted by path"}


def _round(obj, digits: int = 4):
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: _round(v, digits) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_round(v, digits) for v in obj]
    return obj


def compute(data: Path) -> dict:
    """The reference figures of the public files under ``data`` (shared/data)."""
    data = Path(data)
    listed = _listed(data)
    conn = data / "mp3d" / "connectivity"
    scans = (conn / "scans.txt").read_text().split()
    conn_files = [conn / f"{s}_connectivity.json" for s in scans]
    graphs = [read_graph(f)[1] for f in conn_files]
    heights = rs.height_statistics(graphs)
    shape = rs.shape_statistics(graphs)

    meta = data / "knowledge" / "matterport_metadata"
    regions = json.loads((meta / "region_labels.json").read_text())
    with open(meta / "category_mapping.tsv", newline="") as f:
        mapping = list(csv.DictReader(f, delimiter="\t"))

    bbox_files = sorted((data / "reverie" / "bbox_by_scan").glob("*.json"))
    houses = []
    for f in bbox_files:
        objects: dict[str, str] = {}
        for per_vp in json.loads(f.read_text()).values():
            for obj_id, rec in per_vp.items():
                objects[obj_id] = rec["name"]
        houses.append({"objects": [{"category": n} for n in objects.values()]})
    world = rs.world_statistics(houses)

    r2r_file = data / "r2r" / "R2R_train.json"
    episodes = load_r2r(r2r_file)
    texts = [t for e in episodes for t in e.instructions]
    paths = {**rs.path_statistics(episodes), **rs.climbing_paths(graphs, episodes)}
    curve = rs.vocabulary_curve(texts, rs.VOCAB_SIZES, np.random.default_rng(SEED))

    sources = [_source(data, listed, [conn / "scans.txt"]),
               _source(data, listed, conn_files, "mp3d/connectivity/<scan>_connectivity.json"),
               _source(data, listed, [meta / "region_labels.json"]),
               _source(data, listed, [meta / "category_mapping.tsv"]),
               _source(data, listed, bbox_files, "reverie/bbox_by_scan/<scan>.json"),
               _source(data, listed, [r2r_file])]
    return _round({
        "script": SCRIPT,
        "sources": sources,
        "definitions": {
            "span_m": rs.SPAN_M, "climb_m": rs.CLIMB_M,
            "heights": "viewpoint positions (pose[11]) of the included viewpoints; edges: unobstructed, "
                       "both ends included, each undirected edge once, Euclidean length",
            "words": "stages.lib.textmetrics.tokens: stages.lib.text.split_words, punctuation dropped",
            "mention": "an instruction with at least one of the words (whole words)",
            "mention_words": {k: list(v) for k, v in rs.MENTIONS.items()},
            "vocabulary_at": f"mean vocabulary of {rs.VOCAB_SUBSETS} random subsets (numpy seed {SEED}) at each size; "
                             "all instructions at the largest",
            "instruction_words": "whitespace words",
            "region_types_labelled": "region codes less " + ", ".join(repr(c) for c in UNLABELLED_REGIONS),
        },
        "mp3d": {
            **heights,
            **{k: v for k, v in shape.items() if k != "houses"},
            "region_codes": len(regions),
            "region_types_labelled": len([c for c in regions if c not in UNLABELLED_REGIONS]),
            "category_raw_labels": len({row["raw_category"] for row in mapping}),
        },
        "reverie": {"houses": len(bbox_files), "object_names": world["object_names"], "objects": world["objects"]},
        "r2r_train": {
            **paths,
            "mentions": rs.mentions(texts),
            "vocabulary": rs.vocabulary(texts),
            "vocabulary_at": {k: round(v, 1) for k, v in curve.items()},
        },
    })


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=REPO / rs.REFERENCE_NAME)
    args = ap.parse_args()
    ref = compute(args.data)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(ref, indent=1) + "\n")
    mp, r2 = ref["mp3d"], ref["r2r_train"]
    print(f"{args.out}: {mp['houses_spanning']} of {mp['houses']} houses span > {rs.SPAN_M:g} m, "
          f"{mp['edges_climbing']} of {mp['edges']} edges climb > {rs.CLIMB_M:g} m; "
          f"stairs in {r2['mentions']['stairs'] / r2['instructions']:.1%} of {r2['instructions']} instructions")


if __name__ == "__main__":
    main()
