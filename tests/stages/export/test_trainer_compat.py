"""What the trainers need beyond R2R: the probe graph, unique path ids, vocabularies, BERT-encoded
annotations and Matterport3DSimulator skyboxes."""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from schemas.connectivity import PROBE_SCAN, PROBE_VIEWPOINT, dataset_scans, load_connectivity
from schemas.errors import DataError
from schemas.layout import Dataset
from stages.export.trainer_files import build_vocab, envdrop_words
from stages.world import skybox
from tests.stages.export import export_fixtures as fx

WORDS = ["walk", "past", "the", "sofa", "and", "stop", "by", "table", "near", "door", "."]


def test_probe_graph_opens_the_trainers_viewpoint_and_is_no_house(exported):
    conn = exported / "connectivity"
    scan, entries = load_connectivity(conn / f"{PROBE_SCAN}_connectivity.json")
    assert [e.image_id for e in entries] == [PROBE_VIEWPOINT] and entries[0].included
    assert PROBE_SCAN in (conn / "scans.txt").read_text().split()
    assert dataset_scans(conn) == Dataset(exported).scans() == sorted(fx.SCANS)
    from stages.partition.stage import PartitionStage

    assert PROBE_SCAN not in PartitionStage.__new__(PartitionStage).tasks(exported)
    qa = json.loads((exported / "qa" / "metrics.json").read_text())
    assert "every scan in scans.txt" in json.dumps(qa)
    check = [c for c in _checks(qa) if c["name"] == "every scan in scans.txt"][0]
    assert check["status"] == "passed", check


def _checks(obj):
    if isinstance(obj, dict):
        if {"name", "status"} <= set(obj):
            yield obj
        for v in obj.values():
            yield from _checks(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _checks(v)


def test_the_probe_has_a_skybox_in_the_simulators_layout(exported):
    """The simulator preloads the skybox of every scan scans.txt lists, and HAMT's extractor
    renders each listed viewpoint: the probe's placeholder opens as six square faces side by side
    (RGB) with a depth strip of the same layout, grey and 2 m away."""
    folder = exported / "sim" / PROBE_SCAN / skybox.SKYBOX_DIR
    strip = cv2.imread(str(folder / skybox.rgb_name(PROBE_VIEWPOINT)))
    assert strip is not None and strip.shape[1] == 6 * strip.shape[0]
    rgb, depth = skybox.read_skybox(folder, PROBE_VIEWPOINT)
    assert rgb.shape[:3] == (6, strip.shape[0], strip.shape[0]) and depth.shape == rgb.shape[:3]
    assert abs(int(np.median(rgb)) - 128) <= 2
    assert (skybox.skybox_to_depth_mm(depth) == 2000).all()


def test_a_real_probe_scan_is_a_house(tmp_path):
    conn = tmp_path / "connectivity"
    conn.mkdir()
    real = fx.connectivity("x")
    real[0]["image_id"] = PROBE_VIEWPOINT
    (conn / f"{PROBE_SCAN}_connectivity.json").write_text(json.dumps(real))
    assert dataset_scans(conn) == [PROBE_SCAN]


def test_generated_path_ids_must_not_repeat_source_ids(tmp_path):
    root = fx.make_dataset(tmp_path)
    path = root / "annotations" / "R2R_generated.json"
    eps = json.loads(path.read_text())
    eps[1]["path_id"] = 0  # a source house's id
    path.write_text(json.dumps(eps))
    with pytest.raises(DataError) as err:
        fx.run_stages(root, ["export"], export={"shard_episodes": 100, "scenes": False, "skyboxes": False})
    assert err.value.file.endswith("R2R_generated.json") and err.value.field == "path_id"
    assert "path_id 0" in str(err.value.record)


def test_envdrop_words_and_vocab():
    assert envdrop_words("Walk past the sofa, then stop!?  Go...") == \
        ["walk", "past", "the", "sofa", ",", "then", "stop", "!", "?", "go", "..."]
    vocab = build_vocab(["go left."] * 5 + ["go right."] * 4, min_count=5)
    assert vocab == ["<PAD>", "<UNK>", "<EOS>", "go", ".", "left"]  # by count, ties in first-seen order


def test_vocab_files_are_envdrops(exported):
    train = (exported / "annotations" / "train_vocab.txt").read_text().splitlines()
    assert train[:3] == ["<PAD>", "<UNK>", "<EOS>"] and len(set(train)) == len(train)
    texts = [t for e in json.loads((exported / "annotations" / "R2R_train.json").read_text()) for t in e["instructions"]]
    assert train == build_vocab(texts)
    assert len(train) > 3
    trainval = (exported / "annotations" / "trainval_vocab.txt").read_text().splitlines()
    assert set(train) <= set(trainval)


def _bert_dir(tmp_path):
    from transformers import BertTokenizerFast

    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", *WORDS]
    BertTokenizerFast(vocab={w: i for i, w in enumerate(words)}, do_lower_case=True).save_pretrained(tmp_path / "bert")
    return tmp_path / "bert"


def test_encoded_annotations_with_a_local_tokenizer(tmp_path):
    root = fx.make_dataset(tmp_path / "d")
    tok_dir = _bert_dir(tmp_path)
    fx.run_stages(root, ["export"], export={"shard_episodes": 100, "scenes": False, "skyboxes": False,
                                            "bert_tokenizer": str(tok_dir)})
    ids = {w: i for i, w in enumerate(["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", *WORDS])}
    for split in ("train", "heldout", "generated"):
        plain = json.loads((root / "annotations" / f"R2R_{split}.json").read_text())
        enc = json.loads((root / "annotations" / f"R2R_{split}_enc.json").read_text())
        assert [e["path_id"] for e in enc] == [e["path_id"] for e in plain]
        for p, e in zip(plain, enc):
            assert len(e["instr_encodings"]) == len(p["instructions"])
            for text, codes in zip(p["instructions"], e["instr_encodings"]):
                words = text.replace(".", " .").split()
                assert codes == [ids["[CLS]"], *(ids[w] for w in words), ids["[SEP]"]]
            assert len(e["instr_enc"]) == 80 and e["instr_enc"][:len(e["instr_encodings"][0])] == e["instr_encodings"][0]
            assert set(e["instr_enc"][len(e["instr_encodings"][0]):]) <= {ids["[PAD]"]}
    stats = json.loads((root / "manifest.json").read_text())["stages"]["export"]
    assert stats["stats"]["encoded_splits"] == 3


def test_without_tokenizer_encodings_are_skipped_and_said(exported):
    assert not list((exported / "annotations").glob("*_enc.json"))
    stats = json.loads((exported / "manifest.json").read_text())["stages"]["export"]
    assert stats["stats"]["encoded_splits_skipped"] == 3


def test_a_missing_tokenizer_directory_is_an_error(tmp_path):
    root = fx.make_dataset(tmp_path)
    with pytest.raises(DataError, match="bert_tokenizer"):
        fx.run_stages(root, ["export"], export={"scenes": False, "skyboxes": False, "bert_tokenizer": str(tmp_path / "none")})


def _psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * math.log10(255.0 ** 2 / mse)


def test_skyboxes_reproject_to_the_panoramas(exported):
    for scan in fx.SCANS:
        _, entries = load_connectivity(exported / "connectivity" / f"{scan}_connectivity.json")
        folder = exported / "sim" / scan / "matterport_skybox_images"
        assert sorted(p.name for p in folder.iterdir()) == sorted(
            n for e in entries for n in (skybox.rgb_name(e.image_id), skybox.depth_name(e.image_id)))
        for e in entries:
            strip = cv2.imread(str(folder / skybox.rgb_name(e.image_id)))
            assert strip.shape == (fx.PANO_W // 4, 6 * fx.PANO_W // 4, 3)  # six faces side by side
            rgb, depth = skybox.read_skybox(folder, e.image_id)
            pano = cv2.imread(str(exported / "panos" / scan / f"{e.image_id}.rgb.jpg"))[:, :, ::-1]
            back = skybox.faces_to_pano(rgb, skybox.pose_rotation(e.pose), pano.shape[:2])
            assert _psnr(back[8:-8], pano[8:-8]) > 26  # the poles squeeze a face row into a pixel
            mm = cv2.imread(str(exported / "panos" / scan / f"{e.image_id}.depth.png"), cv2.IMREAD_ANYDEPTH)
            back_d = skybox.faces_to_pano(depth, skybox.pose_rotation(e.pose), mm.shape, nearest=True)
            # Matterport3D units, 0.25 mm: four per millimetre
            err = np.abs(back_d.astype(np.int64) - 4 * mm.astype(np.int64))
            assert np.median(err) < 4 * 60, np.median(err)
