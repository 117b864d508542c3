"""Stage dream follows Algorithm 1 and writes a complete, reproducible generated house."""
from __future__ import annotations

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

import fakes
from pipeline.stage import TaskContext
from schemas.connectivity import load_connectivity
from stages.dreamer.data import House, load_house, read_pano, to_tensor
from stages.dreamer.dream import DreamConfig, house_pairs, plan_dream
from stages.dreamer.stage import DreamStage
from stages.dreamer.model import Dreamer, DreamerNetConfig, checkpoint_dict

SMALL = DreamerNetConfig(channels=(8, 16, 16), tex_branch=(8, 8, 16), tex_channels=16, tex_dim=8,
                         disc_channels=(8, 8, 16))


def test_plan_is_algorithm_1():
    a = House("A", [], rooms=[["a0", "a1", "a2"], ["a3", "a4"], ["a5"]], key_nodes=["k0", "k1"])
    b = House("B", [], rooms=[["b0", "b1"], ["b2", "b3", "b4"]], key_nodes=["bk0", "bk1", "bk2"])
    for seed in range(20):
        plan = plan_dream(a, b, np.random.default_rng(seed))
        assert len(plan.rooms) == 3
        for src in plan.rooms:
            sources = {plan.texture_source[vp] for vp in a.rooms[src.room]}
            assert sources == {src.source_viewpoint}, "a room takes one texture source"
            assert src.source_viewpoint in b.rooms[src.source_room]
        assert [k.viewpoint for k in plan.key_nodes] == ["k0", "k1"]
        assert all(plan.texture_source[k] in b.key_nodes for k in a.key_nodes)
        assert plan == plan_dream(a, b, np.random.default_rng(seed))
    chosen = {plan_dream(a, b, np.random.default_rng(s)).rooms[0].source_viewpoint for s in range(40)}
    assert chosen == {"b0", "b1", "b2", "b3", "b4"}, "every view of every room of B can be drawn"


def test_pairs_are_distinct_houses_and_reproducible():
    scans = ["h0", "h1", "h2", "h3"]
    pairs = house_pairs(scans, 30, seed=3)
    assert all(a != b for a, b in pairs) and len(set(pairs[:12])) == 12
    assert pairs == house_pairs(scans, 30, seed=3) and pairs != house_pairs(scans, 30, seed=4)


@pytest.fixture()
def dataset(tmp_path):
    fakes.make_dataset(tmp_path, houses=3, vps=7, size=(32, 64), heldout=1)
    torch.manual_seed(0)
    model = Dreamer(SMALL)
    torch.save(checkpoint_dict(model, step=7, resolution=[32, 64]), tmp_path / "checkpoints.pt")
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints.pt").rename(tmp_path / "checkpoints" / "dreamer.pt")
    return tmp_path, model.eval()


def run_task(root, stage, task, staging):
    ctx = TaskContext("dream", task, root, root / staging, seed=42)
    stage.run(ctx)
    return root / staging


def test_dream_writes_house_c(dataset):
    root, model = dataset
    stage = DreamStage(SimpleNamespace(dream=DreamConfig(num_houses=5), seed=0))
    assert stage.tasks(root) == [f"dream{i:04d}" for i in range(5)]
    out = run_task(root, stage, "dream0001", "s1")
    house = json.loads((out / "houses" / "dream0001.json").read_text())
    meta = house["dream"]
    assert house["split"] == "generated" and house["source"] == "dream"
    assert meta["house_a"] != meta["house_b"] and "house3" not in (meta["house_a"], meta["house_b"])
    assert meta["checkpoint_step"] == 7
    a = load_house(root, meta["house_a"])
    b = load_house(root, meta["house_b"])
    old_of = meta["vp_mapping"]
    assert sorted(old_of.values()) == sorted(a.viewpoints)

    scan, entries = load_connectivity(out / "connectivity" / "dream0001_connectivity.json")
    assert [old_of[e.image_id] for e in entries] == [e.image_id for e in a.entries]
    assert [e.pose for e in entries] == [e.pose for e in a.entries]
    assert [e.unobstructed for e in entries] == [e.unobstructed for e in a.entries]

    rooms = json.loads((out / "rooms" / "dream0001.json").read_text())
    assert [[old_of[v] for v in r] for r in rooms["rooms"]] == a.rooms
    assert [old_of[v] for v in rooms["key_nodes"]] == a.key_nodes

    # Every room of C is dressed by one view of one room of B; key nodes by key nodes of B.
    for src in meta["room_mapping"]:
        assert src["source_viewpoint"] in b.rooms[src["source_room"]]
    assert all(k["source_viewpoint"] in b.key_nodes for k in meta["key_node_mapping"])
    source = {vp: s["source_viewpoint"] for s in meta["room_mapping"] for vp in a.rooms[s["room"]]}
    source.update({k["viewpoint"]: k["source_viewpoint"] for k in meta["key_node_mapping"]})

    for new, old in old_of.items():
        assert (out / "panos" / scan / f"{new}.depth.png").read_bytes() == \
            (root / "panos" / a.scan / f"{old}.depth.png").read_bytes()
        got = read_pano(out / "panos" / scan / f"{new}.rgb.jpg")
        want = model.swap(to_tensor([read_pano(root / "panos" / b.scan / f"{source[old]}.rgb.jpg")]),
                          to_tensor([read_pano(root / "panos" / a.scan / f"{old}.rgb.jpg")]))
        err = np.abs(got.astype(float) - (want[0].permute(1, 2, 0).numpy() * 255)).mean()
        assert err < 3, f"{new}: the panorama is not G(f^T of its source, f^S of A's view) (error {err:.1f})"


def test_dream_is_reproducible(dataset):
    root, _ = dataset
    stage = DreamStage(SimpleNamespace(dream=DreamConfig(num_houses=3), seed=0))
    one, two = run_task(root, stage, "dream0002", "s1"), run_task(root, stage, "dream0002", "s2")
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert all((one / f).read_bytes() == (two / f).read_bytes() for f in files)
    assert cv2.imread(str(next(one.rglob("*.rgb.jpg")))) is not None


def test_qa_dreams_a_checkpoint_once_when_another_holds_the_same_weights():
    """With ablation_steps == steps the snapshot at the ablation's step is the final model:
    QA's per-checkpoint table reuses its row instead of dreaming the pairs again."""
    from stages.dreamer.metrics import Measurer, same_weights

    torch.manual_seed(0)
    full, other = Dreamer(SMALL).eval(), Dreamer(SMALL).eval()
    twin = Dreamer(SMALL).eval()
    twin.load_state_dict(full.state_dict())
    assert same_weights(full, twin) and not same_weights(full, other)
    dreamt = []
    pair = SimpleNamespace(a=House("A", ["a0"], rooms=[["a0"]], key_nodes=[]))
    stub = SimpleNamespace(models={"full": (full, {"resolution": [32, 64], "step": 9}),
                                   "full_at_ablation": (twin, {"resolution": [32, 64], "step": 9}),
                                   "noreg": (other, {"resolution": [32, 64], "step": 9})},
                           dream=lambda name, p: dreamt.append(name) or {})
    rows = Measurer.model_rows(stub, [pair], "no truth here", SimpleNamespace(clip=None), classes=False)
    assert dreamt == ["full", "noreg"]
    assert rows["full_at_ablation"] == rows["full"] and set(rows) == {"full", "full_at_ablation", "noreg"}


def test_dream_by_shading_writes_the_baseline_and_qa_scores_it_beside_the_others(dataset):
    """``method: shading`` needs no checkpoint and writes each view of A recoloured from its source
    view of B; QA's candidates on a pair are every method, the exported one read back from disk."""
    from schemas.layout import Dataset
    from stages.dreamer.data import read_classes
    from stages.dreamer.metrics import CANDIDATES, Measurer, exported_pairs
    from stages.dreamer.transfer import shading_transfer

    root, _ = dataset
    (root / "checkpoints" / "dreamer.pt").unlink()
    stage = DreamStage(SimpleNamespace(dream=DreamConfig(num_houses=2, method="shading"), seed=0))
    assert all("dreamer.pt" not in str(p) for p in stage.inputs(root, "dream0000"))
    out = run_task(root, stage, "dream0000", "s1")
    house = json.loads((out / "houses" / "dream0000.json").read_text())
    meta = house["dream"]
    assert meta["method"] == "shading"
    a, b = load_house(root, meta["house_a"]), load_house(root, meta["house_b"])
    source = {vp: s["source_viewpoint"] for s in meta["room_mapping"] for vp in a.rooms[s["room"]]}
    source.update({k["viewpoint"]: k["source_viewpoint"] for k in meta["key_node_mapping"]})
    pano = lambda scan, vp, kind="rgb": root / "panos" / scan / f"{vp}.{kind}.{'jpg' if kind == 'rgb' else 'png'}"
    for new, old in meta["vp_mapping"].items():
        want = shading_transfer(read_pano(pano(a.scan, old)), read_classes(pano(a.scan, old, "sem")),
                                read_pano(pano(b.scan, source[old])), read_classes(pano(b.scan, source[old], "sem")))
        got = read_pano(out / "panos" / "dream0000" / f"{new}.rgb.jpg")
        assert np.abs(got.astype(float) - want).mean() < 3, new

    for rel in ("houses", "panos/dream0000", "connectivity", "rooms"):  # publish the house as the stage would
        (root / rel).mkdir(parents=True, exist_ok=True)
        for f in (out / rel).iterdir():
            if f.is_file():
                (root / rel / f.name).write_bytes(f.read_bytes())
    [pair] = [p for p in exported_pairs(root, 5) if p.scan == "dream0000"]
    measurer = SimpleNamespace(root=root, ds=Dataset(root), models={})
    named = Measurer.candidates(measurer, pair)
    assert set(named) == set(CANDIDATES) - {"learned"} and "shading" in CANDIDATES
    assert all(set(images) == set(pair.plan.texture_source) for images in named.values())
    vp = next(iter(pair.exported))
    assert np.array_equal(named["shading"][vp], read_pano(pair.exported[vp]))  # the exported dream, as written
    assert not np.array_equal(named["transfer"][vp], named["shading"][vp])


def test_a_measured_pair_keeps_its_key_nodes_and_spreads_the_rest():
    from pathlib import Path

    from stages.dreamer.dream import DreamPlan
    from stages.dreamer.metrics import PairToMeasure, capped

    vps = [f"v{i:02d}" for i in range(40)]
    a, b = House("a", [], key_nodes=["v07", "v31"]), House("b", [])
    pair = PairToMeasure(a, b, DreamPlan(texture_source={vp: "s" + vp for vp in vps}),
                         exported={vp: Path(vp) for vp in vps}, method="ked", scan="dream0000")
    small = capped(pair, 10)
    kept = list(small.plan.texture_source)
    assert len(kept) == 10 and {"v07", "v31"} <= set(kept) and kept == sorted(kept)  # the plan's order
    assert set(small.exported) == set(kept) and all(small.plan.texture_source[vp] == "s" + vp for vp in kept)
    gaps = np.diff([int(vp[1:]) for vp in kept if vp not in ("v07", "v31")])
    assert gaps.max() <= 6  # spread over the house, not its first ten
    assert capped(pair, 40) is pair and capped(pair, None) is pair and len(pair.plan.texture_source) == 40
