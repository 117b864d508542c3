"""Export checks: trainer paths, features, scans.txt, candidates, USD and MCAP, read back from the files."""
from __future__ import annotations

from stages.qa import checks as qa_checks
from stages.qa.builder import Report, section, table


def build(r: Report) -> dict:
    d = r.data
    root = d.ds.root
    annotated = {ep.scan for eps in d.exported.values() for ep in eps}
    results = qa_checks.path_checks(d.exported, d.graphs)
    results += [
        qa_checks.feature_check(root, d.graphs, r.encoder),
        qa_checks.scans_check(root, d.scans, annotated),
        qa_checks.candidates_check(root, d.graphs),
        qa_checks.usd_check(root, d.scans, r.params.usd_validate),
        qa_checks.mcap_check(root, r.params.mcap_full_reads),
    ]
    r.metrics["checks"] = [c.as_dict() for c in results]
    rows = [[c.name, {"cls": c.status, "text": c.status}, c.detail] for c in results]
    failed = sum(c.status == qa_checks.FAILED for c in results)
    note = f"{failed} failed." if failed else "No check failed."
    return section("checks", "Export checks", notes=[note + " Absent means the input is not in the dataset."],
                   tables=[table(["check", "status", "detail"], rows)])
