"""The validation controls (docs/validation.md section 5) on the tiny dataset: each control's pool
is what it claims. S-R trains on half of the train houses and none of the others; S+T's features
of the dreamt houses are the ground-truth re-renders' (the ``truth`` stage); S+Go's
instructions are the world's own seed generator's; S+Gs has as many pairs as the S+B pool."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.config import RunOptions, load_config
from pipeline.runner import run_pipeline
from schemas.layout import Dataset
from stages.nav import data as vdata
from stages.nav.agents import agent_config
from stages.nav.tasks import instruction_run
from stages.validate.stage import ValidateConfig
from tests.stages.nav.conftest import SHORT, copy_dataset


def _run(ds: Dataset, condition: str, **changes):
    p = ValidateConfig(agents=["envdrop"], **changes)
    return instruction_run(ds, p, "envdrop", condition, agent_config("envdrop", {}), 0, "cpu")


def test_s_minus_r_trains_on_half_the_train_houses(tiny):
    ds = Dataset(tiny)
    train = ds.houses(["train"])
    kept = vdata.half_houses(train)
    assert len(kept) == (len(train) + 1) // 2 and set(kept) < set(train)
    assert vdata.half_houses(list(reversed(train))) == kept  # fixed, whatever the order
    full, half = _run(ds, "S"), _run(ds, "S-R")
    assert {e.scan for e in half.train} == set(kept)
    assert half.train == [e for e in full.train if e.scan in set(kept)]
    # The dropped houses (R) are no dreamt house and evaluation is the same for both.
    dropped = set(train) - set(kept)
    assert dropped and not dropped & set(ds.houses(["generated"]))
    assert half.pool is None and half.splits == full.splits


def test_subsampled_pool_has_the_sb_pools_size(tiny):
    ds = Dataset(tiny)
    n = 10
    sb = _run(ds, "S+B", backtranslate_paths=n)
    gs, g = _run(ds, "S+Gs", backtranslate_paths=n), _run(ds, "S+G", backtranslate_paths=n)
    assert len(sb.pool) == n == vdata.backtranslation_pool_size(ds, n)
    assert len(gs.pool) == len(sb.pool) < len(g.pool)
    pool_g = g.pool.chunks[0][0]
    pool_gs = gs.pool.chunks[0][0]
    assert set(pool_gs) <= set(pool_g)  # the same pairs, fewer of them
    assert pool_gs == _run(ds, "S+Gs", backtranslate_paths=n).pool.chunks[0][0]  # the same subsample every run


def test_seed_instructions_come_from_the_world_generator(tiny):
    from stages.dreamer.truth import rebuild_procedural, world_settings
    from stages.world.instructions import make_episodes, path_events, realise
    from stages.world.house import generate_house
    from stages.world.navgraph import build_graph
    from stages.world.render import Renderer
    from schemas.errors import read_json

    ds = Dataset(tiny)
    world = world_settings(ds)
    # The rebuilt source house and its generator give exactly the world stage's seed episodes.
    scan = ds.houses(["train"])[0]
    rng = np.random.default_rng(ds.house(scan).seed)
    house = generate_house(rng, int(world["min_rooms"]), int(world["max_rooms"]))
    graph = build_graph(house, Renderer(house, nthreads=1), rng, float(world["viewpoint_spacing"]),
                        float(world["max_edge_length"]), float(world["prune_beta"]))
    assert graph.ids == rebuild_procedural(ds, scan, world)[1].ids
    want = read_json(ds.source_episodes_path(scan))
    got = make_episodes(house, graph, scan, rng, len(want), len(want[0]["instructions"]))
    assert [e["instructions"] for e in got] == [e["instructions"] for e in want]

    # S+Go: the dreamt houses' paths, each with as many instructions as the speaker wrote, by
    # path_events + realise on the dreamt house's truth (A's house with B's materials).
    generated = ds.episodes("generated")
    seeded = vdata.seed_instruction_episodes(ds, generated)
    assert [(e.path_id, e.scan, e.path, e.heading) for e in seeded] == \
        [(e.path_id, e.scan, e.path, e.heading) for e in generated]
    assert [len(e.instructions) for e in seeded] == [len(e.instructions) for e in generated]
    assert not {t for e in seeded for t in e.instructions} & {t for e in generated for t in e.instructions}
    e = seeded[0]
    meta = ds.house(e.scan).dream
    a_house, a_graph = rebuild_procedural(ds, meta.house_a, world)
    b_house, _ = rebuild_procedural(ds, meta.house_b, world, with_graph=False)
    truth = dataclasses.replace(a_house, bank=b_house.bank)
    path = [a_graph.ids.index(meta.vp_mapping[vp]) for vp in e.path]
    events = path_events(truth, a_graph, path, e.heading)
    rng = np.random.default_rng([vdata.CONTROL_SEED, e.path_id])
    assert e.instructions == [realise(rng, events) for _ in e.instructions]
    # The pool the run trains on holds those instructions.
    run = _run(ds, "S+Go")
    texts = {x.instruction for x in run.pool.chunks[0][0]}
    assert texts == {t for x in seeded for t in x.instructions}


@pytest.fixture(scope="module")
def with_truth(tiny, tmp_path_factory):
    root = copy_dataset(tiny, tmp_path_factory.mktemp("truth") / "ds")
    run_pipeline(load_config("tiny", overrides=SHORT), root, ["truth"], RunOptions(progress=False, workers=1),
                 echo=lambda *_: None)
    return root


def test_truth_features_are_the_ground_truth_rerenders(with_truth):
    import h5py

    from stages.clip.model import load_clip
    from stages.dreamer.truth import GroundTruth
    from stages.features.stage import encode_viewpoints
    from stages.truth.stage import encode_panoramas, texture_sources, truth_panoramas

    ds = Dataset(with_truth)
    generated = ds.houses(["generated"])
    scan = generated[0]
    meta = ds.house(scan).dream
    gt = GroundTruth(with_truth)
    panos = truth_panoramas(ds, scan, gt, load_config("tiny").world.jpeg_quality)
    vps = ds.included_viewpoints(scan)
    assert set(panos) == set(vps) == set(meta.vp_mapping)
    # A's geometry (depth exactly A's) with B's materials (the texture source view's room).
    frames = gt.swaps(meta.house_a, meta.house_b, texture_sources(ds, scan))
    from PIL import Image
    for new, old in list(meta.vp_mapping.items())[:3]:
        with Image.open(ds.pano_path(meta.house_a, old, "depth")) as im:
            assert np.array_equal(np.array(im), frames[old].depth)
        assert np.abs(panos[new].astype(int) - frames[old].rgb.astype(int)).mean() < 8  # JPEG only
    clip = load_clip(ds.checkpoint_path("clip"))
    want = encode_panoramas(clip, [panos[vp] for vp in vps], 8, "cpu")
    dreamt = encode_viewpoints(clip, [ds.pano_path(scan, vp) for vp in vps], 8, "cpu")
    with h5py.File(vdata.truth_features_path(ds), "r") as h5:
        assert len(h5) == sum(len(ds.included_viewpoints(s)) for s in generated)
        got = np.stack([h5[f"{scan}_{vp}"][()] for vp in vps])
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(got - dreamt).mean() > 1e-3  # not the dreamer's images

    # S+T trains on S+G's pool with those features in the dreamt houses, the others' unchanged.
    st, sg = _run(ds, "S+T"), _run(ds, "S+G")
    assert st.pool.chunks[0][0] == sg.pool.chunks[0][0]
    g, data_t, data_g = st.env.data.graphs, st.env.data, sg.env.data
    names = np.asarray(g.scans)[g.node_scan]
    for node, (s, vp) in enumerate(zip(names, g.vp_ids)):
        if s == scan:
            np.testing.assert_allclose(data_t.features[node], got[vps.index(vp)])
        elif s not in generated:
            np.testing.assert_array_equal(data_t.features[node], data_g.features[node])


def test_controls_are_tasks_and_name_the_missing_stage(tiny, tmp_path):
    from schemas.errors import DataError
    from stages.validate.stage import ValidateStage

    config = load_config("tiny", overrides=["validation.agents=[envdrop]", "validation.ablations=none",
                                             "validation.seeds=1",
                                             "validation.conditions=[S, S+G, S+Go, S+Gs, S-R]"])
    assert ValidateStage(config).tasks(tiny) == [f"envdrop_{c}_seed0" for c in ("S", "S+G", "S+Go", "S+Gs", "S-R")]
    # The defaults stay without the controls; S+T needs the truth stage's features.
    assert "S+T" not in load_config("tiny").validation.conditions
    config = load_config("tiny", overrides=["validation.conditions=[S, S+T]", "validation.agents=[envdrop]"])
    with pytest.raises(DataError, match="run the 'truth' stage"):
        ValidateStage(config).tasks(tiny)
