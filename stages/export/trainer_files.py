"""The files MP3D-based trainers read as they are: scans.txt, R2R splits, the candidate file,
the probe graph, vocabularies and BERT-encoded annotations.

The navigation graph (stages.lib.graphlib) is the one EnvDrop, HAMT and DUET build: an edge wherever
``unobstructed`` holds and both ends are ``included``, weighted by the Euclidean distance between
the pose translations. Every path the export writes is checked against it.

What each trainer needs beyond the R2R files (their loaders, at their public heads):
  - the probe graph: all four open Matterport3D viewpoint ``PROBE_VIEWPOINT`` of ``PROBE_SCAN``
    to compute their angle features (the simulator's headings only; rendering is off there);
  - ``train_vocab.txt`` / ``trainval_vocab.txt``: EnvDrop's word vocabularies;
  - ``R2R_<split>_enc.json``: HAMT and DUET read ``instr_encodings`` (BERT ids per instruction,
    ``[CLS] ... [SEP]``); Recurrent-VLN-BERT's augmentation reader takes ``instr_enc`` (the first
    instruction, padded to 80 ids as its ``pad_instr_tokens`` pads) and drops items without it.
"""
from __future__ import annotations

import re
import string
from collections import Counter
from pathlib import Path

import numpy as np

from schemas.connectivity import PROBE_SCAN, PROBE_VIEWPOINT
from schemas.errors import DataError
from schemas.layout import LAYOUT
from schemas.r2r import R2REpisode, path_problem
from schemas.views import VIEW_ELEVATION, VIEW_HEADING, wrap

# Relative to the dataset root, as strings: the export's episode order and ctx.output use them.
SOURCE_ANNOTATIONS = str(LAYOUT.source_r2r_path)
GENERATED_ANNOTATIONS = str(LAYOUT.generated_r2r_path)
CANDIDATES = str(LAYOUT.candidates_path)
SCANS_TXT = str(LAYOUT.scans_txt)
PROBE_GRAPH = str(LAYOUT.connectivity_path(PROBE_SCAN))
VOCABS = {str(LAYOUT.vocab_path("train")): ("train",), str(LAYOUT.vocab_path("trainval")): ("train", "heldout")}
BASE_VOCAB = ("<PAD>", "<UNK>", "<EOS>")  # EnvDrop's base_vocab, in its order
VOCAB_MIN_COUNT = 5  # EnvDrop's build_vocab default
VLNBERT_MAX_LEN = 80  # Recurrent-VLN-BERT's --maxInput default


def edge_index(graph) -> np.ndarray:
    """(E, 2) node indices of every undirected edge, i < j, in graphlib's edge order."""
    return np.array([(graph.index[a], graph.index[b]) for a, b, _ in graph.edges()], dtype=np.int64).reshape(-1, 2)


def check_paths(episodes: list[R2REpisode], graphs: dict, file: str | Path) -> None:
    """DataError naming the episode and field of the first invalid path."""
    for i, ep in enumerate(episodes):
        if ep.scan not in graphs:
            raise DataError(file, f"{i} (path_id {ep.path_id})", "scan", f"no connectivity for scan {ep.scan!r}")
        problem = path_problem(ep, graphs[ep.scan])
        if problem is not None:
            raise DataError(file, f"{i} (path_id {ep.path_id})", *problem)


def candidates(graph) -> dict[str, dict[str, list[float]]]:
    """{vp: {neighbour: [view_index, angular_distance, relative_heading, relative_elevation]}}.

    The view is the one of the 36 whose centre is nearest (in heading and elevation) to the
    direction of the neighbour's camera; the relative angles are measured from that view's
    centre, as MatterSim reports navigable locations.
    """
    vh, ve = VIEW_HEADING, VIEW_ELEVATION
    out: dict[str, dict[str, list[float]]] = {}
    w = graph.weights
    for i in range(graph.n):
        nbrs = w.indices[w.indptr[i]:w.indptr[i + 1]]
        d = graph.positions[nbrs] - graph.positions[i]
        heading = np.arctan2(d[:, 0], d[:, 1])
        elevation = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
        rel_h = wrap(heading[:, None] - vh[None, :])  # (n, 36)
        rel_e = elevation[:, None] - ve[None, :]
        dist = np.hypot(rel_h, rel_e)
        best = dist.argmin(axis=1)
        rows = np.arange(len(nbrs))
        out[graph.ids[i]] = {
            graph.ids[j]: [int(best[k]), float(dist[k, best[k]]), float(rel_h[k, best[k]]), float(rel_e[k, best[k]])]
            for k, j in zip(rows, nbrs)
        }
    return out


def annotation_file(split: str) -> str:
    return str(LAYOUT.r2r_path(split))


def viewpoint_rooms(house: dict | None) -> dict[str, int]:
    """Viewpoint id -> ground-truth room id of a validated houses/<scan>.json record (HouseFile)."""
    return {v["id"]: v["room"] for v in (house or {}).get("viewpoints", [])}


def enc_file(split: str) -> str:
    return str(LAYOUT.r2r_enc_path(split))


def probe_graph() -> list[dict]:
    """The one-viewpoint graph of the probe: an identity-heading camera at the origin, no edges.

    The trainers only read the simulator's heading and elevation there, so its pose is arbitrary.
    """
    pose = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 1.5, 0.0, 0.0, 0.0, 1.0]
    return [{"image_id": PROBE_VIEWPOINT, "pose": pose, "included": True, "visible": [False],
             "unobstructed": [False], "height": 1.5}]


def check_unique_path_ids(files: list[tuple[str | Path, list[R2REpisode]]]) -> None:
    """DataError at the first path_id that an earlier record of any split already has."""
    seen: dict[int, str] = {}
    for file, episodes in files:
        for i, ep in enumerate(episodes):
            if ep.path_id in seen:
                raise DataError(file, f"{i} (path_id {ep.path_id})", "path_id",
                                f"path_id {ep.path_id} is also in {seen[ep.path_id]} (trainers key results by it)")
            seen[ep.path_id] = f"{Path(file).name} record {i}"


_WORD_SPLIT = re.compile(r"(\W+)")


def envdrop_words(sentence: str) -> list[str]:
    """Words as EnvDrop's Tokenizer.split_sentence cuts them: split on non-alphanumerics,
    lower case, a run of punctuation broken into characters unless it is all full stops."""
    words = []
    for w in (t.strip().lower() for t in _WORD_SPLIT.split(sentence.strip())):
        if not w:
            continue
        if all(c in string.punctuation for c in w) and not all(c == "." for c in w):
            words.extend(w)
        else:
            words.append(w)
    return words


def build_vocab(instructions: list[str], min_count: int = VOCAB_MIN_COUNT) -> list[str]:
    """EnvDrop's vocabulary: its base words, then every word seen ``min_count`` times, by count."""
    count = Counter(w for text in instructions for w in envdrop_words(text))
    return list(BASE_VOCAB) + [w for w, n in count.most_common() if n >= min_count]


def load_bert_tokenizer(path: str | Path):
    """A BERT tokenizer from a local directory (transformers; never the network)."""
    from transformers import AutoTokenizer

    path = Path(path)
    if not path.is_dir():
        raise DataError(path, "-", "export.bert_tokenizer", "not a directory (a BERT tokenizer saved with save_pretrained)")
    try:
        return AutoTokenizer.from_pretrained(str(path), local_files_only=True)
    except (OSError, ValueError) as exc:
        raise DataError(path, "-", "export.bert_tokenizer", f"could not load a tokenizer: {exc}") from None


def encoded_record(ep: R2REpisode, tokenizer, max_len: int = VLNBERT_MAX_LEN) -> dict:
    """An R2R record with ``instr_encodings`` (HAMT, DUET) and ``instr_enc`` (Recurrent-VLN-BERT)."""
    cls, sep, pad = tokenizer.cls_token_id, tokenizer.sep_token_id, tokenizer.pad_token_id
    tokens = [tokenizer.convert_tokens_to_ids(tokenizer.tokenize(t)) for t in ep.instructions]
    first = tokens[0][: max_len - 2] if tokens else []
    rec = ep.model_dump(mode="json", exclude_none=True)
    rec["instr_encodings"] = [[cls, *t, sep] for t in tokens]
    rec["instr_enc"] = [cls, *first, sep] + [pad] * (max_len - len(first) - 2)
    return rec
