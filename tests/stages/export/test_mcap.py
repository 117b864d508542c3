"""MCAP shards: round trip, the indexed reader and summary, the channel schemas, the IterableDataset."""
import json

import jsonschema
import numpy as np
import pytest
from torch.utils.data import DataLoader

from stages.export.dataset import McapEpisodes, shard_files
from stages.export.mcap_shards import CHANNELS, Episode, Step, encode_jpeg, read_shard, schema_bytes, write_shard


def _episodes(n, rng):
    out = []
    for e in range(n):
        steps = [Step(f"v{s}", [1.0, 0, 0, s, 0, 1.0, 0, 0, 0, 0, 1.0, 1.5, 0, 0, 0, 1.0], 0.5 * s, 0.0, 12 + s,
                      encode_jpeg(rng.integers(0, 255, (12, 16, 3), dtype=np.uint8), 90)) for s in range(2 + e % 3)]
        out.append(Episode(e, "generated", "gen-0001", 100 + e, 0, f"walk {e} steps.", [s.viewpoint for s in steps],
                           0.25, 2.0 * e, steps))
    return out


def test_round_trip_with_the_indexed_reader(tmp_path):
    from mcap.reader import make_reader

    eps = _episodes(7, np.random.default_rng(0))
    path = tmp_path / "s.mcap"
    assert write_shard(path, eps, chunk_size=4096) == 7
    back = list(read_shard(path))
    assert [b["episode"] for b in back] == list(range(7))
    for ep, b in zip(eps, back):
        assert b["instruction"] == ep.instruction and b["path"] == ep.path and b["path_id"] == ep.path_id
        assert [s["pose"] for s in b["steps"]] == [s.pose for s in ep.steps]
        assert b["images"] == [s.jpeg for s in ep.steps]
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) > 1 and all(c.compression == "zstd" for c in summary.chunk_indexes)
        assert all(c.message_index_offsets for c in summary.chunk_indexes)  # indexed
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        counts = {topics[c]: n for c, n in summary.statistics.channel_message_counts.items()}
        steps = sum(len(e.steps) for e in eps)
        assert counts == {"/episode": 7, "/trajectory": steps, "/camera": steps}
        validators = {name: jsonschema.Draft202012Validator(json.loads(schema_bytes(name))) for _, name in CHANNELS}
        n = 0
        for schema, channel, msg in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            validators[schema.name].validate(json.loads(msg.data))
            n += 1
        assert n == 7 + 2 * steps


def test_an_episode_without_steps_is_refused(tmp_path):
    ep = _episodes(1, np.random.default_rng(0))[0]
    ep.steps = []
    with pytest.raises(ValueError):
        write_shard(tmp_path / "x.mcap", [ep])


def test_pipeline_shards_hold_every_episode_with_its_views(exported):
    index = json.loads((exported / "shards" / "index.json").read_text())
    source = json.loads((exported / "annotations" / "R2R_source.json").read_text())
    generated = json.loads((exported / "annotations" / "R2R_generated.json").read_text())
    pairs = sum(len(e["instructions"]) for e in source + generated)
    assert index["episodes"] == pairs and len(index["shards"]) == -(-pairs // 3)
    eps = [ep for p in shard_files(exported) for ep in read_shard(p, decode_images=True)]
    assert [e["episode"] for e in eps] == list(range(pairs))
    assert {e["split"] for e in eps} == {"train", "heldout", "generated"}
    cands = json.loads((exported / "annotations" / "scanvp_candview_relangles.json").read_text())
    for e in eps:
        assert [s["viewpoint"] for s in e["steps"]] == e["path"]
        for s, nxt in zip(e["steps"], e["path"][1:]):
            assert s["view_index"] == cands[f"{e['scan']}_{s['viewpoint']}"][nxt][0]
        assert all(img.shape == (120, 160, 3) for img in e["images"])


def _collect(ds, workers):
    loader = DataLoader(ds, batch_size=None, num_workers=workers)
    return [ep["episode"] for ep in loader]


def test_dataset_splits_shards_over_workers_and_shuffles(exported):
    ds = McapEpisodes(exported, shuffle=True, seed=3, buffer_size=4, decode_images=False)
    total = json.loads((exported / "shards" / "index.json").read_text())["episodes"]
    two = _collect(ds, 2)
    assert sorted(two) == list(range(total))  # every episode once, none twice
    assert _collect(ds, 2) == two  # the same epoch replays exactly
    ds.set_epoch(1)
    assert _collect(ds, 2) != two and sorted(_collect(ds, 0)) == list(range(total))
    few = McapEpisodes(shard_files(exported)[:1], shuffle=False)
    ids = _collect(few, 2)  # fewer shards than workers: each worker keeps every other episode
    assert sorted(ids) == [0, 1, 2]
    ep = next(iter(McapEpisodes(exported, shuffle=False)))
    assert ep["poses"].shape == (len(ep["path"]), 4, 4) and ep["images"].shape[1:] == (120, 160, 3)
    assert list(ep["viewpoints"]) == ep["path"]
