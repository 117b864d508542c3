"""The QA stage: metrics and checks on the fixture export, absent inputs, and the page in Chromium."""
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from pipeline.stage import CheckFailed
from tests.stages.export import export_fixtures as fx

CHROMIUM = Path("/usr/bin/chromium")


def test_every_export_check_passes(exported):
    metrics = json.loads((exported / "qa" / "metrics.json").read_text())
    status = {c["name"]: c["status"] for c in metrics["checks"]}
    assert set(status.values()) == {"passed"}, status
    assert len(status) == 9
    assert metrics["partition"]["source"]["purity"] == pytest.approx(4 / 5)  # one viewpoint of five is off
    assert metrics["graph"]["generated"]["mean_edge_m"] == pytest.approx(2.0)
    assert metrics["instructions"]["generated"]["instructions"] == 8
    html = (exported / "qa" / "report.html").read_text()
    assert "src=\"http" not in html and "href=\"http" not in html  # self-contained
    assert html.count("data:image/png;base64,") >= 10


def test_broken_exports_fail_their_checks(exported, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(exported, root)
    (root / "connectivity" / "scans.txt").write_text("srcA\nsrcB\n")
    (root / "shards" / "episodes-00001.mcap").write_bytes(b"not an mcap file")
    eps = json.loads((root / "annotations" / "R2R_heldout.json").read_text())
    eps[0]["distance"] += 1.0
    (root / "annotations" / "R2R_heldout.json").write_text(json.dumps(eps))
    with pytest.raises(CheckFailed, match="3 QA check") as err:
        fx.run_stages(root, ["qa"])
    for name in ("every scan in scans.txt", "MCAP readable", "distance matches"):
        assert name in str(err.value)
    # The report is written all the same, so the failures can be read.
    status = {c["name"]: c["status"] for c in json.loads((root / "qa" / "metrics.json").read_text())["checks"]}
    assert status["every scan in scans.txt"] == "failed"
    assert status["MCAP readable"] == "failed"
    assert status["distance matches"] == "failed"
    assert status["paths shortest"] == "passed"
    # envdream qa says so and exits non-zero, also on a rerun that finds the report up to date.
    from pipeline.cli import main

    for _ in range(2):
        assert main(["qa", "--out", str(root), "--no-progress"]) == 1


def test_a_malformed_rooms_file_is_named_with_its_record_and_field(exported, tmp_path):
    from schemas.errors import DataError

    root = tmp_path / "ds"
    shutil.copytree(exported, root)
    path = next((root / "rooms").glob("*.json"))
    rec = json.loads(path.read_text())
    rec["key_nodes"] = "all of them"
    path.write_text(json.dumps(rec))
    with pytest.raises(DataError) as err:
        fx.run_stages(root, ["qa"])
    assert err.value.file == str(path) and err.value.record == rec["scan"] and err.value.field == "key_nodes"


def test_a_dataset_with_only_graphs_gets_a_report_that_says_what_is_absent(tmp_path):
    root = tmp_path / "bare"
    (root / "connectivity").mkdir(parents=True)
    (root / "connectivity" / "srcA_connectivity.json").write_text(json.dumps(fx.connectivity("srcA")))
    fx.run_stages(root, ["qa"])
    metrics = json.loads((root / "qa" / "metrics.json").read_text())
    assert {c["status"] for c in metrics["checks"]} == {"absent"}
    html = (root / "qa" / "report.html").read_text()
    assert "No rooms/&lt;scan&gt;.json" in html and "No annotations" in html


def _chromium(page: Path, tmp_path: Path) -> tuple[str, list[str]]:
    """(DOM after load, console messages) of a page in headless Chromium."""
    if not CHROMIUM.exists():
        pytest.skip("needs Debian's chromium at /usr/bin/chromium (apt-get install -y chromium)")
    profile = tmp_path / f"profile-{page.stem}"
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000",
           "--dump-dom", page.resolve().as_uri()]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    console = [line for line in out.stderr.splitlines() if ":CONSOLE" in line]
    return out.stdout, console


def _images(dom: str) -> tuple[int, int]:
    import re

    total = int(re.search(r'data-images-total="(\d+)"', dom).group(1))
    loaded = int(re.search(r'data-images-loaded="(\d+)"', dom).group(1))
    return total, loaded


def test_report_renders_in_chromium_without_errors(exported, tmp_path):
    dom, console = _chromium(exported / "qa" / "report.html", tmp_path)
    assert console == []
    total, loaded = _images(dom)
    assert total >= 10 and loaded == total
    assert "Export checks" in dom and "Navigation graphs" in dom


def test_chromium_check_sees_a_broken_page(exported, tmp_path):
    """The same check on a page with a broken image and a script error: it must not pass."""
    html = (exported / "qa" / "report.html").read_text()
    broken = tmp_path / "broken.html"
    broken.write_text(html.replace("</main>", '<img src="data:image/png;base64,AAAA"><script>undefinedCall();</script></main>'))
    dom, console = _chromium(broken, tmp_path)
    total, loaded = _images(dom)
    assert loaded == total - 1
    assert any("undefinedCall" in line for line in console)
