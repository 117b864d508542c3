import json
import subprocess
import sys
from pathlib import Path

from pipeline.cli import main
from pipeline.registry import ENTRIES
from tests.schemas.test_schemas import entry

REPO = Path(__file__).resolve().parents[2]


def envdream(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


def write_house(folder: Path, scan: str, n: int = 6) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    edges = {(i, i + 1) for i in range(n - 1)}
    path = folder / f"{scan}_connectivity.json"
    path.write_text(json.dumps([entry(i, n, edges) for i in range(n)]))
    return path


def test_stages_lists_every_stage_in_order(capsys):
    assert main(["stages"]) == 0
    out = capsys.readouterr().out
    positions = [out.index(e.name) for e in ENTRIES]
    assert positions == sorted(positions)
    assert "not built" not in out


def test_unknown_config_key_is_one_line_and_nonzero():
    res = envdream("run", "--profile", "tiny", "--set", "world.bogus=1", "--out", "/nonexistent/x")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "unknown config key 'world.bogus'" in res.stderr
    assert "Traceback" not in res.stderr


def test_bad_input_names_file_record_field_without_traceback(tmp_path):
    write_house(tmp_path / "conn", "good")
    bad = write_house(tmp_path / "conn", "bad")
    records = json.loads(bad.read_text())
    records[3]["unobstructed"][2] = False  # asymmetric with record 2
    bad.write_text(json.dumps(records))
    res = envdream("partition", str(tmp_path / "conn"), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert str(bad) in res.stderr and "record 2" in res.stderr and "unobstructed[3]" in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "out" / "rooms").exists() or not any((tmp_path / "out" / "rooms").iterdir())
    debug = envdream("--debug", "partition", str(tmp_path / "conn"), "--out", str(tmp_path / "out"))
    assert "Traceback" in debug.stderr


def test_partition_then_status_table(tmp_path, capsys):
    root = tmp_path / "ds"
    for scan in ("alpha", "beta"):
        write_house(root / "connectivity", scan)
    assert main(["run", "--profile", "tiny", "--stages", "partition", "--out", str(root), "--no-progress"]) == 0
    assert sorted(p.name for p in (root / "rooms").iterdir()) == ["alpha.json", "beta.json"]
    capsys.readouterr()
    assert main(["status", "--out", str(root)]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()[1:]}
    assert rows["partition"] == ["2/2", "done"]
    assert rows["world"] == ["0/3", "not", "run"]  # the tiny profile has 3 source houses, none made here


def test_a_bug_in_a_command_is_a_traceback_not_a_user_error(monkeypatch, tmp_path):
    """Only bad input (DataError, ConfigError) becomes a one-line error; a KeyError or a missing
    file raised by the code itself is a bug and must show as one."""
    import pytest

    import stages.partition.stage

    for exc in (KeyError("a bug"), FileNotFoundError("a bug")):
        def broken(*args, exc=exc, **kwargs):
            raise exc

        monkeypatch.setattr(stages.partition.stage, "partition_folder", broken)
        with pytest.raises(type(exc)):
            main(["partition", str(tmp_path), "--out", str(tmp_path / "out")])


def test_a_stage_module_that_fails_to_import_raises_its_own_error(tmp_path, monkeypatch):
    import pytest

    from pipeline.registry import StageEntry

    (tmp_path / "broken_stage_module.py").write_text("raise AttributeError('a bug at import time')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(AttributeError, match="a bug at import time"):
        StageEntry("x", "x", "broken_stage_module:Stage", "broken_stage_module:Config").stage_class()


def test_unknown_stage_name_is_one_line_and_nonzero():
    res = envdream("run", "--profile", "tiny", "--stages", "world,bogus", "--out", "/nonexistent/x")
    assert res.returncode == 2 and "unknown stage 'bogus'" in res.stderr and "Traceback" not in res.stderr


def test_every_shipped_profile_is_a_valid_config():
    # A profile keeping a field a stage no longer has is refused (extra="forbid") only when
    # someone runs it; this catches it when the field is removed.
    from pipeline.config import PROFILES_DIR, load_config

    names = sorted(p.stem for p in PROFILES_DIR.glob("*.yaml"))
    assert {"default", "tiny"} <= set(names)
    for name in names:
        assert load_config(name).profile == name


def test_a_dataset_another_run_holds_is_one_line_naming_the_holder(tmp_path):
    import os
    import socket

    lock = tmp_path / "ds" / ".state" / "lock"
    lock.parent.mkdir(parents=True)
    holder = os.getppid()  # alive, on this host, and not the run below
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": holder, "started": 0}))
    res = envdream("run", "--profile", "tiny", "--out", str(tmp_path / "ds"), "--stages", "world")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"pid {holder}" in res.stderr and str(lock) in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "ds" / "houses").exists()
