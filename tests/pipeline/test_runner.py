import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.pipeline import toy_stages
from pipeline.files import TMP_SUFFIX
from pipeline.runner import read_marker, task_key
from schemas.errors import DataError


def dataset_files(root: Path) -> dict[str, bytes]:
    """Every output file, excluding run bookkeeping (timings differ between runs)."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and ".state" not in p.parts and p.name != "manifest.json"
    }


def test_outputs_markers_and_manifest(tmp_path):
    summaries = toy_stages.run(tmp_path, workers=1)
    assert [s.stage for s in summaries] == ["make", "sum"]
    assert summaries[0].ran == 6 and summaries[1].ran == 6
    files = dataset_files(tmp_path)
    assert len([f for f in files if f.startswith("toy/") and f.endswith(".npy")]) == 6
    assert files["toy/houses.txt"].decode().split() == [f"house{i:02d}" for i in range(6)]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["make"]["houses"] == 6
    assert manifest["stages"]["sum"]["tasks"] == 6
    assert "torch" in manifest["versions"]
    marker = read_marker(tmp_path, "make", "house03")
    assert set(marker["outputs"]) == {"toy/house03.json", "toy/house03.npy"}
    assert (tmp_path / ".state" / "logs" / "make" / "house03.log").exists()


def test_the_manifest_records_what_each_stage_cost(tmp_path):
    from schemas.manifest import load_manifest

    toy_stages.run(tmp_path, workers=2, make__sleep=0.2)
    cost = load_manifest(tmp_path / "manifest.json").stages["make"].cost
    assert cost.task_wall_s >= 6 * 0.2 and cost.wall_s > 0.2 and cost.task_cpu_s > 0
    assert cost.peak_rss_mb > 100  # the driver and its two workers, each a Python with numpy
    assert read_marker(tmp_path, "make", "house01")["cost"]["wall_s"] >= 0.2
    toy_stages.run(tmp_path, workers=2, make__sleep=0.2)  # up to date: the cost of the making run stays
    assert load_manifest(tmp_path / "manifest.json").stages["make"].cost == cost


def test_rerun_skips_done_and_redoes_changed(tmp_path):
    toy_stages.run(tmp_path, workers=1)
    again = toy_stages.run(tmp_path, workers=1)
    assert [s.ran for s in again] == [0, 0]
    # A deleted output is redone, and only that task.
    (tmp_path / "toy" / "house02.npy").unlink()
    again = toy_stages.run(tmp_path, workers=1)
    assert again[0].ran == 1 and again[1].ran == 0  # same json content: sum is still valid
    # A changed config section redoes that stage only.
    again = toy_stages.run(tmp_path, workers=1, sum__scale=2.0)
    assert [s.ran for s in again] == [0, 6]
    # An output changed by hand no longer has its marker's hash: its own task makes it again,
    # and the task that reads it stays up to date, its input being what it read before.
    made = (tmp_path / "toy" / "house04.json").read_text()
    (tmp_path / "toy" / "house04.json").write_text(json.dumps({"house": "house04", "values": [1.0]}))
    again = toy_stages.run(tmp_path, workers=1, sum__scale=2.0)
    assert [s.ran for s in again] == [1, 0] and (tmp_path / "toy" / "house04.json").read_text() == made
    # A changed input redoes the downstream task that reads it.
    again = toy_stages.run(tmp_path, workers=1, sum__scale=2.0, make__values=3)
    assert [s.ran for s in again] == [6, 6]
    values = json.loads((tmp_path / "toy" / "house04.json").read_text())["values"]
    assert json.loads((tmp_path / "sums" / "house04.json").read_text()) == {"sum": sum(values) * 2.0, "label": "toy"}


def test_a_field_read_from_another_section_redoes_the_stage_that_reads_it(tmp_path):
    toy_stages.run(tmp_path, workers=1)
    before = dataset_files(tmp_path)
    again = toy_stages.run(tmp_path, workers=1, make__label="renamed")
    # make reruns (its own section changed) and writes the same bytes, so sum's inputs are as
    # before: only the declared read makes sum redo its tasks.
    assert {k: v for k, v in dataset_files(tmp_path).items() if k.startswith("toy/")} == \
        {k: v for k, v in before.items() if k.startswith("toy/")}
    assert again[1].ran == 6
    assert json.loads((tmp_path / "sums" / "house00.json").read_text())["label"] == "renamed"


def test_reading_an_undeclared_field_of_another_section_is_a_bug():
    stage = toy_stages.MakeStage(toy_stages.config())
    with pytest.raises(RuntimeError, match="does not declare it in reads_config"):
        stage.setting("sum.scale")


@pytest.mark.parametrize("stage_ref,override", [
    ("stages.sample.stage:SampleStage", "caption.instructions_per_path=1"),
    ("stages.caption.stage:CaptionStage", "sample.splits=[train]"),
    ("stages.qa.stage:QAStage", "features.encoder=resnet152"),
])
def test_pipeline_stages_fingerprint_the_fields_they_read_from_other_sections(stage_ref, override):
    from pipeline.config import load_config
    from pipeline.registry import StageEntry

    cls = StageEntry("x", "x", stage_ref, stage_ref).stage_class()
    base, changed = load_config("tiny"), load_config("tiny", overrides=[override])
    assert cls(base).fingerprint() != cls(changed).fingerprint()


def test_same_seed_same_bytes_and_pool_matches_inline(tmp_path):
    toy_stages.run(tmp_path / "a", workers=1)
    toy_stages.run(tmp_path / "b", workers=2)
    assert dataset_files(tmp_path / "a") == dataset_files(tmp_path / "b")


def test_local_and_ray_give_identical_outputs(tmp_path):
    pytest.importorskip("ray")
    toy_stages.run(tmp_path / "local", executor="local", workers=2)
    toy_stages.run(tmp_path / "ray", executor="ray", workers=2)
    local, ray_files = dataset_files(tmp_path / "local"), dataset_files(tmp_path / "ray")
    assert len(local) == 6 * 2 + 1 + 6
    assert local == ray_files


def _probes(root: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((root / "probe").glob("*.json"))]


def test_declared_resources_reach_ray_and_the_device_is_resolved_in_the_worker(tmp_path):
    pytest.importorskip("ray")
    toy_stages.run(tmp_path, executor="ray", workers=4, stages=["probe"])
    probes = _probes(tmp_path)
    assert len(probes) == 2
    for p in probes:
        assert p["ray"]["CPU"] == 2 and "GPU" not in p["ray"]  # threads = 2; no GPU in this cluster
        assert p["threads"] == 2 and p["device"] == "cpu"  # "auto", resolved where the task ran


def test_a_ray_cluster_started_apart_runs_the_project_code_it_is_sent(tmp_path):
    """A head started with `ray start --head` (a real cluster of one machine): the job ships the
    project with its runtime_env, and workers import that copy, not this checkout."""
    pytest.importorskip("ray")
    import socket
    import shutil

    ray_bin = Path(sys.executable).with_name("ray")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    temp = Path("/tmp") / f"ray-{os.getpid()}"  # Ray's socket paths must stay short
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RAY_ADDRESS")}
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}"],
                            cwd="/", env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            with socket.socket() as sock:
                if sock.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.5)
        time.sleep(3)
        toy_stages.run(tmp_path / "ray", executor="ray", stages=["make", "sum", "probe"],
                       ray_address=f"127.0.0.1:{port}")
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        head.wait(timeout=60)
        shutil.rmtree(temp, ignore_errors=True)
    repo = Path(toy_stages.__file__).resolve().parents[2]
    probes = _probes(tmp_path / "ray")
    assert len(probes) == 2
    for p in probes:
        assert not Path(p["code"]).is_relative_to(repo), p["code"]  # the shipped copy
        assert "runtime_resources" in p["code"] and p["ray"]["CPU"] == 2
    toy_stages.run(tmp_path / "local", workers=1)
    assert dataset_files(tmp_path / "local") == {k: v for k, v in dataset_files(tmp_path / "ray").items()
                                                 if not k.startswith("probe/")}


def test_kill_mid_stage_then_resume_matches_uninterrupted(tmp_path):
    repo = Path(toy_stages.__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo))
    cmd = [sys.executable, "-m", "tests.pipeline.toy_stages", str(killed := tmp_path / "killed")]
    proc = subprocess.Popen(cmd + ["0.4"], env=env)
    deadline = time.time() + 60
    done_dir = killed / ".state" / "done" / "make"
    while time.time() < deadline and len(list(done_dir.glob("*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(list(done_dir.glob("*.json"))) < 6, "the run finished before it could be killed"
    # The rerun is the same command; the reference run is never interrupted.
    subprocess.run(cmd + ["0.0"], env=env, check=True)
    toy_stages.run(tmp_path / "clean", workers=1)
    assert dataset_files(killed) == dataset_files(tmp_path / "clean")
    assert not list(killed.rglob(f"*{TMP_SUFFIX}"))
    assert not any((killed / ".state" / "staging").rglob("*"))


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads worker processes from Linux's /proc")
def test_killing_a_run_takes_its_worker_processes_with_it(tmp_path):
    repo = Path(toy_stages.__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo))
    cmd = [sys.executable, "-m", "tests.pipeline.toy_stages", str(tmp_path / "run"), "30", "2"]
    proc = subprocess.Popen(cmd, env=env)
    workers: list[int] = []
    deadline = time.time() + 60
    while time.time() < deadline and len(workers) < 2:  # the two pool workers (and a tracker)
        time.sleep(0.1)
        # Each thread lists the children it started: the pool is started on a stage's thread.
        workers = [int(p) for t in Path(f"/proc/{proc.pid}/task").glob("*/children") for p in _read(t).split()]
    while time.time() < deadline and not list((tmp_path / "run" / ".state" / "staging").rglob("*.json")):
        time.sleep(0.1)  # the workers are inside their tasks
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(workers) >= 2, workers
    deadline = time.time() + 15
    while time.time() < deadline and any(map(_alive, workers)):
        time.sleep(0.1)
    left = [pid for pid in workers if _alive(pid)]
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"worker processes outlived the killed run: {left}"


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:  # the thread ended between listing and reading
        return ""


def _as_if_written_by_its_task(root: Path, stage: str, task: str) -> None:
    """Record the task's outputs as they are now in its marker: a stage that wrote bad data
    (a changed output is otherwise remade by its task before anything reads it)."""
    from pipeline.files import atomic_write_json, sha256_file
    from pipeline.runner import marker_path

    marker = read_marker(root, stage, task)
    marker["outputs"] = {rel: sha256_file(root / rel) for rel in marker["outputs"]}
    atomic_write_json(marker_path(root, stage, task), marker)


def test_bad_input_names_file_record_field_and_keeps_earlier_outputs(tmp_path):
    toy_stages.run(tmp_path, workers=1)
    before = dataset_files(tmp_path)
    bad = tmp_path / "toy" / "house01.json"
    bad.write_text(json.dumps({"house": "house01", "values": "oops"}))
    _as_if_written_by_its_task(tmp_path, "make", "house01")
    with pytest.raises(DataError) as err:
        toy_stages.run(tmp_path, workers=1, sum__scale=3.0)
    msg = str(err.value)
    assert str(bad) in msg and "house01" in msg and "'values'" in msg
    after = dataset_files(tmp_path)
    # The failing task wrote nothing, and the make stage's files are intact.
    assert after["sums/house01.json"] == before["sums/house01.json"]
    assert {k: v for k, v in after.items() if k.startswith("toy/") and k != "toy/house01.json"} == \
        {k: v for k, v in before.items() if k.startswith("toy/") and k != "toy/house01.json"}


def test_fewer_tasks_remove_the_outputs_of_the_dropped_ones(tmp_path):
    toy_stages.run(tmp_path, workers=1)
    summaries = toy_stages.run(tmp_path, workers=1, make__houses=4)
    assert sorted(p.name for p in (tmp_path / "toy").glob("*.npy")) == [f"house{i:02d}.npy" for i in range(4)]
    assert sorted(p.name for p in (tmp_path / "sums").iterdir()) == [f"house{i:02d}.json" for i in range(4)]
    assert summaries[1].stats == {"sums": 4}  # totals over the markers, not over what ran
    assert not (tmp_path / ".state" / "done" / "make" / "house05.json").exists()


def test_a_redone_task_leaves_none_of_its_old_outputs(tmp_path):
    toy_stages.run(tmp_path, workers=1)
    assert (tmp_path / "toy" / "house00.npy").exists()
    toy_stages.run(tmp_path, workers=1, make__values=0)  # MakeStage writes no .npy for empty values
    assert not list((tmp_path / "toy").glob("*.npy"))
    assert len(list((tmp_path / "toy").glob("*.json"))) == 6


def test_scratch_belongs_to_one_key_and_goes_when_the_task_is_done(tmp_path):
    stale = tmp_path / ".state" / "scratch" / "make" / "house01" / "0123456789abcdef"
    stale.mkdir(parents=True)
    toy_stages.run(tmp_path, workers=1)  # MakeStage asserts that it never sees the stale folder
    assert not any((tmp_path / ".state" / "scratch").rglob("*.txt"))


def test_scratch_survives_a_change_of_the_fields_a_task_resumes_across(tmp_path):
    def keys(**overrides):
        stage = toy_stages.MakeStage(toy_stages.config(**overrides))
        return task_key(stage, tmp_path, "house01"), task_key(stage, tmp_path, "house01", resuming=True)

    (before, scratch_before), (after, scratch_after) = keys(make__sleep=0.5), keys()
    assert before != after and scratch_before == scratch_after  # redone, but from its scratch
    assert keys(make__values=999)[1] != scratch_after  # other output: a fresh scratch folder
    state = tmp_path / ".state" / "scratch" / "make" / "house01" / scratch_before[:16] / "state.txt"
    state.parent.mkdir(parents=True)
    state.write_text("half done")  # as a run with sleep 0.5 leaves it when killed
    make = toy_stages.run(tmp_path, workers=1)[0]
    assert make.stats["resumed"] == 1  # house01 found its state; the other five started afresh
    assert read_marker(tmp_path, "make", "house01")["stats"]["resumed"] == 1


def test_outputs_named_by_the_staging_layout_land_in_place_under_a_relative_out(tmp_path, monkeypatch):
    """`make augment` passes a relative --out: a path of ctx.out is then relative too and must
    not be joined to the staging folder a second time."""
    from pipeline.stage import TaskContext

    monkeypatch.chdir(tmp_path)
    staging = Path("data/runs/x/.state/staging/t")
    ctx = TaskContext(stage="s", task="t", root=Path("data/runs/x"), staging=staging, seed=0)
    written = ctx.write_text(ctx.out.rooms_path("h1"), "{}")
    assert written == staging / "rooms" / "h1.json" and (tmp_path / staging / "rooms" / "h1.json").is_file()
    assert ctx.write_text("rooms/h2.json", "{}") == staging / "rooms" / "h2.json"


def test_verify_finds_a_truncated_output_and_run_redoes_only_its_task(tmp_path, capsys):
    from pipeline.cli import main
    from pipeline.runner import verify

    toy_stages.run(tmp_path / "clean", workers=1)
    root = tmp_path / "ds"
    toy_stages.run(root, workers=1)
    assert verify(root) == []
    npy = root / "toy" / "house03.npy"
    npy.write_bytes(npy.read_bytes()[:100])  # truncated in place: the same name, a shorter file
    (root / "sums" / "house05.json").unlink()
    assert verify(root) == [("make", "house03", "toy/house03.npy", "changed"),
                            ("sum", "house05", "sums/house05.json", "missing")]
    assert main(["status", "--out", str(root), "--verify"]) == 1
    out = capsys.readouterr().out
    assert "make house03: toy/house03.npy changed" in out and "2 outputs of 2 finished tasks" in out
    again = toy_stages.run(root, workers=1)
    assert [s.ran for s in again] == [1, 1]
    assert verify(root) == [] and dataset_files(root) == dataset_files(tmp_path / "clean")


def test_a_second_run_is_refused_while_the_first_lives_and_allowed_after_it_was_killed(tmp_path):
    from pipeline.lock import DatasetLocked

    repo = Path(toy_stages.__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo))
    root = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-m", "tests.pipeline.toy_stages", str(root), "5"], env=env)
    lock = root / ".state" / "lock"
    deadline = time.time() + 60
    while time.time() < deadline and not lock.is_file():
        time.sleep(0.05)
    try:
        with pytest.raises(DatasetLocked, match=f"another run is working on this dataset .*pid {proc.pid}"):
            toy_stages.run(root, workers=1)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert lock.is_file()  # a SIGKILL leaves it; its holder is gone, so the next run takes it over
    toy_stages.run(root, workers=1)
    assert not lock.exists()
    toy_stages.run(tmp_path / "clean", workers=1)
    assert dataset_files(root) == dataset_files(tmp_path / "clean")


@pytest.fixture()
def small_disk(tmp_path):
    """A 2 MiB tmpfs the test mounts (root only), and a function that grows it to 32 MiB."""
    mount = tmp_path / "small"
    mount.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root and mount): {res.stderr.strip()}")
    try:
        yield mount, lambda: subprocess.run(["mount", "-o", "remount,size=32m", str(mount)], check=True)
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_a_full_disk_stops_with_one_line_marks_nothing_half_done_and_resumes(small_disk, tmp_path):
    from pipeline.runner import DiskFull, verify

    mount, grow = small_disk
    root = mount / "ds"
    big = {"make__values": 60_000}  # 480 KB a house: six do not fit in 2 MiB
    with pytest.raises(DiskFull, match=r"no space left on device while make house\d\d wrote its outputs \(.* MiB free"):
        toy_stages.run(root, workers=1, **big)
    done = list((root / ".state" / "done" / "make").glob("*.json"))
    assert len(done) < 6 and verify(root) == []  # every task marked done has all its outputs
    assert not list(root.rglob(f"*{TMP_SUFFIX}")) and not any((root / ".state" / "staging").rglob("*"))
    grow()
    toy_stages.run(root, workers=1, **big)
    toy_stages.run(tmp_path / "clean", workers=1, **big)
    assert dataset_files(root) == dataset_files(tmp_path / "clean")


def test_a_ray_worker_node_lost_mid_stage_is_survived(tmp_path):
    """A real three-node Ray cluster on this machine (a head without CPUs, two one-CPU worker
    nodes); one worker node is killed while its task is in flight: Ray runs the lost task again
    on the other node, the run completes, and its files equal an undisturbed local run's."""
    pytest.importorskip("ray")
    import threading

    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    try:
        nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
        cluster.wait_for_nodes()
        outcome: dict = {}

        def run():
            try:
                start = time.perf_counter()
                toy_stages.run(tmp_path / "ray", executor="ray", ray_address=cluster.address, make__sleep=3.0)
                outcome["seconds"] = time.perf_counter() - start
            except BaseException as exc:  # re-raised below, in the test's thread
                outcome["error"] = exc

        thread = threading.Thread(target=run)
        thread.start()
        staging = tmp_path / "ray" / ".state" / "staging" / "make"
        deadline = time.time() + 120
        while time.time() < deadline and len(list(staging.glob("house*"))) < 2:
            time.sleep(0.1)  # both nodes are inside a task
        assert len(list(staging.glob("house*"))) >= 2, "the tasks never started"
        cluster.remove_node(nodes[0], allow_graceful=False)
        thread.join(timeout=300)
        assert not thread.is_alive(), "the run hung after losing a node"
        if "error" in outcome:
            raise outcome["error"]
    finally:
        cluster.shutdown()
    # The lost task ran again: its second run found the scratch state its first one left.
    resumed = [t for t in (f"house{i:02d}" for i in range(6))
               if read_marker(tmp_path / "ray", "make", t)["stats"]["resumed"]]
    assert resumed, "no task was lost with the node"
    print(f"run with a node lost: {outcome['seconds']:.1f} s, tasks run again: {resumed}")
    toy_stages.run(tmp_path / "local", workers=1)
    assert dataset_files(tmp_path / "ray") == dataset_files(tmp_path / "local")


def test_a_worker_that_cannot_see_the_dataset_says_which_node_and_folder(tmp_path):
    import socket

    from pipeline.runner import TaskSpec, execute_task

    missing = tmp_path / "not-shared" / "ds"
    spec = TaskSpec("make", "house00", "key", str(missing), toy_stages.config().model_dump(mode="json"), "cpu",
                    tuple((e.name, e.section, e.stage_ref, e.config_ref) for e in toy_stages.ENTRIES))
    with pytest.raises(DataError, match=f"node {socket.gethostname()} cannot see the dataset folder"):
        execute_task(spec)
