"""Check the procedural houses' Matterport3D object categories against Matterport3D's own table
and write the small shipped table of them.

    .venv/bin/python scripts/build_object_catalog.py [--tsv PATH] [--out PATH] [--check]

Reads ``category_mapping.tsv`` (niessner/Matterport metadata, default
``../shared/data/knowledge/matterport_metadata/category_mapping.tsv`` beside the repository),
finds the raw name of every ``stages.world.catalog.MATTERPORT_CATEGORIES`` entry in its
``raw_category`` column, checks that the mpcat40 class catalog.py gives the category is the one
the TSV gives the name, and writes ``data/knowledge/object_catalog.json``: one record per
category (category, raw name, mpcat40 class, Matterport3D's count of the name). ``--check``
compares with the shipped file instead of writing it. The default run reads neither file:
catalog.py holds what the houses need.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from stages.world.catalog import CATEGORIES, MATTERPORT_CATEGORIES  # noqa: E402

TSV = REPO.parent / "shared" / "data" / "knowledge" / "matterport_metadata" / "category_mapping.tsv"
OUT = REPO / "data" / "knowledge" / "object_catalog.json"
SOURCE = ("niessner/Matterport metadata/category_mapping.tsv (raw_category, count, mpcat40), "
          "via shared/data/knowledge/matterport_metadata/")


def build(tsv: Path) -> dict:
    """The table, or SystemExit naming the first category the TSV does not bear out."""
    if not tsv.is_file():
        raise SystemExit(f"{tsv}: no such file; category_mapping.tsv (niessner/Matterport metadata) is needed to build "
                         "or check the object catalogue")
    with tsv.open(newline="") as f:
        rows = {r["raw_category"].strip(): r for r in csv.DictReader(f, delimiter="\t")}
    records = []
    for cat, (raw, cls, _) in MATTERPORT_CATEGORIES.items():
        row = rows.get(raw)
        if row is None:
            raise SystemExit(f"{tsv}: no raw_category {raw!r} (catalog.MATTERPORT_CATEGORIES[{cat!r}])")
        if row["mpcat40"] != cls or CATEGORIES[cat][0] != cls:
            raise SystemExit(f"{tsv}: raw_category {raw!r} is mpcat40 {row['mpcat40']!r}, catalog.py says {cls!r} ({cat!r})")
        records.append({"category": cat, "raw_category": raw, "mpcat40": cls, "count": int(row["count"])})
    return {"source": SOURCE, "categories": records}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tsv", type=Path, default=TSV)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="compare with --out instead of writing it")
    a = ap.parse_args()
    table = build(a.tsv)
    # one category a line: small, and a change shows as one line in a diff
    lines = ",\n  ".join(json.dumps(r) for r in table["categories"])
    text = f'{{"source": {json.dumps(table["source"])},\n "categories": [\n  {lines}\n]}}\n'

    if a.check:
        if not a.out.is_file() or a.out.read_text() != text:
            raise SystemExit(f"{a.out}: differs from what {a.tsv} and catalog.py give; rerun without --check")
        print(f"{a.out}: {len(table['categories'])} categories, as {a.tsv.name} and catalog.py give")
        return
    a.out.write_text(text)
    print(f"wrote {a.out}: {len(table['categories'])} categories")


if __name__ == "__main__":
    main()
