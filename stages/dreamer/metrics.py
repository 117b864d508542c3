"""Quality of dreamt houses for the QA report, against ground-truth swaps and baselines.

Two sets of house pairs are measured:

- ``exported``: the dream stage's own outputs, the first ``houses`` generated houses as they
  are on disk (JPEG, at the source panoramas' size), with Algorithm 1's choices read back from
  ``houses/<scan>.json``;
- ``heldout``: pairs of held-out houses (no training stage saw either), dreamt afresh with the
  same Algorithm 1 and seeded choices.

On both, every panorama is compared at the dreamer's resolution with its ground truth
(``truth.py``: A's geometry rendered with the materials of the room of B its texture came from),
and so are the baselines on the same panoramas: ``identity`` (A unchanged), ``transfer`` (per-class
colour transfer) and ``shading`` (A's shading times B's class mean colour; both ``transfer.py``);
``learned`` is the dreamer (the exported houses
themselves when the dream stage ran it, else dreamt afresh). ``fidelity.py`` defines the
measures. Texture consistency is judged by a fixed descriptor (per class group, Lab statistics
and edge energy) that none of the models compared was trained with, on every candidate and on
the ground truth, whose gap is what a perfect swap scores.

Each dreamer checkpoint (the full model, its weights at the ablation's step, the ablation
without L_reg) also dreams the exported pairs afresh, for the ablation's table: fidelity,
semantic consistency (CLIP-like feature distance between A's views and the dream's, eq. 5) and
realism (Frechet distance of CLIP-like features of dreamt and source views).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from pathlib import Path

import cv2
import numpy as np
import scipy.linalg
import torch

from schemas.layout import Dataset
from stages.dreamer import fidelity
from stages.dreamer.config import ABLATION_CHECKPOINT, CHECKPOINT, FULL_AT_ABLATION
from stages.dreamer.data import House, load_house, read_classes, read_pano, to_tensor
from stages.dreamer.dream import DreamPlan, dream_panoramas, house_pairs, plan_dream, transfer_panoramas
from stages.dreamer.losses import HORIZON_VIEWS, Frozen
from stages.dreamer.model import load_dreamer
from stages.dreamer.truth import GroundTruth
from stages.world.catalog import MPCAT40_INDEX

MODELS = {"full": CHECKPOINT, "full_at_ablation": FULL_AT_ABLATION, "noreg": ABLATION_CHECKPOINT}
CANDIDATES = ("learned", "shading", "transfer", "identity")
JUDGE_GROUPS = {"floor": (MPCAT40_INDEX["floor"],), "wall": (MPCAT40_INDEX["wall"],), "ceiling": (MPCAT40_INDEX["ceiling"],)}


def frechet_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to the rows of x and of y."""
    mx, my = x.mean(0), y.mean(0)
    cx, cy = np.cov(x, rowvar=False), np.cov(y, rowvar=False)
    covmean = scipy.linalg.sqrtm(cx @ cy)
    if np.iscomplexobj(covmean):
        covmean = covmean.real
    return float(((mx - my) ** 2).sum() + np.trace(cx + cy - 2 * covmean))


def room_labels(house: House) -> dict[str, str]:
    labels = {vp: f"room{i}" for i, room in enumerate(house.rooms) for vp in room}
    labels.update({vp: f"key{vp}" for vp in house.key_nodes})
    return labels


# ---------------------------------------------------------------- the texture judge

def texture_descriptor(image: np.ndarray, sem: np.ndarray) -> np.ndarray:
    """Per class group (floor, walls, ceiling, everything else): Lab mean and spread and the
    mean luminance gradient; NaN for a group the panorama does not show."""
    lab = fidelity.to_lab(image)
    grad = np.hypot(cv2.Sobel(lab[..., 0], cv2.CV_32F, 1, 0), cv2.Sobel(lab[..., 0], cv2.CV_32F, 0, 1))
    known = np.isin(sem, [c for cs in JUDGE_GROUPS.values() for c in cs])
    masks = [np.isin(sem, cs) for cs in JUDGE_GROUPS.values()] + [~known & (sem > 0)]
    out = []
    for m in masks:
        if m.sum() < fidelity.MIN_CLASS_PIXELS:
            out += [np.nan] * 7
            continue
        px = lab[m]
        out += [*px.mean(0), *px.std(0), float(grad[m].mean())]
    return np.asarray(out, np.float64)


def texture_consistency(descriptors: np.ndarray, labels: list[str]) -> dict[str, float]:
    """Mean cosine of standardised descriptors between views of one room of the dreamt house,
    and between views of different rooms; the gap is KED's texture-consistency claim."""
    d = np.asarray(descriptors, np.float64)
    mean, std = np.nanmean(d, 0), np.nanstd(d, 0)
    z = np.nan_to_num((d - mean) / np.where(std > 1e-9, std, 1.0))
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-9)
    sim = z @ z.T
    same, diff = [], []
    for i, j in combinations(range(len(labels)), 2):
        (same if labels[i] == labels[j] else diff).append(sim[i, j])
    s = float(np.mean(same)) if same else float("nan")
    o = float(np.mean(diff)) if diff else float("nan")
    return {"texture_same_room": s, "texture_other_room": o, "texture_gap": s - o}


# ---------------------------------------------------------------- the pairs measured

@dataclass
class PairToMeasure:
    a: House
    b: House
    plan: DreamPlan
    exported: dict[str, Path] = field(default_factory=dict)
    """A's viewpoint -> the exported dreamt panorama (exported pairs only)."""
    method: str | None = None
    """What dreamt the exported panoramas."""
    scan: str | None = None


def capped(pair: PairToMeasure, panoramas: int | None) -> PairToMeasure:
    """The pair measured on at most ``panoramas`` of A's viewpoints: its key nodes, then others
    evenly spread over the plan's order (room by room), so that a large house costs what a small one does."""
    vps = list(pair.plan.texture_source)
    if panoramas is None or len(vps) <= panoramas:
        return pair
    keep = [vp for vp in pair.a.key_nodes if vp in pair.plan.texture_source][:panoramas]
    rest = [vp for vp in vps if vp not in keep]
    room = panoramas - len(keep)
    keep = set(keep + [rest[int(i * len(rest) / room)] for i in range(room)])
    plan = replace(pair.plan, texture_source={vp: pair.plan.texture_source[vp] for vp in vps if vp in keep})
    return replace(pair, plan=plan, exported={vp: p for vp, p in pair.exported.items() if vp in plan.texture_source})


def exported_pairs(root: Path, n: int) -> list[PairToMeasure]:
    """The first ``n`` generated houses, with Algorithm 1's choices as the dream stage recorded them."""
    ds = Dataset(root)
    out = []
    for scan in ds.houses(["generated"])[:n]:
        meta = ds.house(scan).dream
        if meta is None:
            continue
        a, b = load_house(root, meta.house_a), load_house(root, meta.house_b)
        plan = DreamPlan(rooms=list(meta.room_mapping), key_nodes=list(meta.key_node_mapping))
        for src in meta.room_mapping:
            for vp in a.rooms[src.room]:
                plan.texture_source[vp] = src.source_viewpoint
        for k in meta.key_node_mapping:
            plan.texture_source[k.viewpoint] = k.source_viewpoint
        exported = {old: ds.pano_path(scan, new) for new, old in meta.vp_mapping.items() if old in plan.texture_source}
        out.append(PairToMeasure(a, b, plan, exported, meta.method, scan))
    return out


def heldout_pairs(root: Path, n: int, seed: int) -> list[PairToMeasure]:
    scans = Dataset(root).houses(["heldout"])
    loaded = {s: load_house(root, s) for s in scans}
    return [PairToMeasure(loaded[a], loaded[b], plan_dream(loaded[a], loaded[b], np.random.default_rng([seed, i])))
            for i, (a, b) in enumerate(house_pairs(scans, n, seed))]


def resize_to(img: np.ndarray, size: tuple[int, int], interpolation=cv2.INTER_AREA) -> np.ndarray:
    """``img`` at ``size`` = (H, W): area filter for images, nearest for class maps."""
    return img if img.shape[:2] == tuple(size) else cv2.resize(img, (size[1], size[0]), interpolation=interpolation)


# ---------------------------------------------------------------- measuring

@dataclass
class Example:
    """One dreamt panorama beside what it is compared with, for the report's figure."""

    label: str
    images: dict[str, np.ndarray]
    """"A", "B" (the texture source), each candidate, "truth": uint8 RGB at A's size."""


@dataclass
class DreamerEvaluation:
    metrics: dict
    examples: list[Example] = field(default_factory=list)


class Scores:
    """Per-panorama scores of one candidate over several houses, and its texture consistency."""

    def __init__(self):
        self.rows: list[dict[str, float]] = []
        self.judged: dict[int, list] = {}

    def add(self, image: np.ndarray, truth: np.ndarray | None, sem: np.ndarray | None, house: int, label: str,
            peaks_only: bool = False) -> None:
        """``image``, ``truth`` and ``sem`` at the size compared; ``house`` groups the texture judge."""
        row = fidelity.spectral_peaks(image)
        if truth is not None and not peaks_only:
            row.update(psnr=fidelity.psnr(image, truth), ssim=fidelity.ssim(image, truth),
                       colour_distance=fidelity.colour_distance(image, truth, sem),
                       structure=fidelity.structure_score(image, truth),
                       texture_distance=fidelity.texture_distance(image, truth, sem))
        self.rows.append(row)
        if sem is not None:
            self.judged.setdefault(house, []).append((texture_descriptor(image, sem), label))

    def summary(self) -> dict[str, float]:
        out = {k: float(np.mean([r[k] for r in self.rows])) for k in self.rows[0]} if self.rows else {}
        # Texture consistency within each house (views of different houses are not compared).
        per_house = [texture_consistency(np.stack([d for d, _ in items]), [lab for _, lab in items])
                     for items in self.judged.values() if len(items) > 1]
        if per_house:
            out.update({k: float(np.nanmean([h[k] for h in per_house])) for k in per_house[0]})
        return out


class Measurer:
    """Dreams, renders the truth and scores; one per report (houses are rebuilt once each)."""

    def __init__(self, root: Path, device: str, seed: int, models: dict | None = None):
        """``models``: {name: (frozen dreamer, checkpoint)}, by default the dataset's checkpoints."""
        self.root, self.ds, self.device, self.seed = Path(root), Dataset(root), device, seed
        self.truth = GroundTruth(root)
        if models is None:
            models = {name: load_dreamer(self.root / rel, device) for name, rel in MODELS.items() if (self.root / rel).is_file()}
        self.models = models
        self.size = tuple(self.models["full"][1]["resolution"]) if "full" in self.models else None
        self._truths: dict[tuple, dict[str, np.ndarray]] = {}

    def truths(self, pair: PairToMeasure) -> dict[str, np.ndarray]:
        """{A's viewpoint: its ground-truth swap, uint8 RGB at A's size}, rendered once per pair."""
        key = (pair.a.scan, pair.b.scan, tuple(sorted(pair.plan.texture_source.items())))
        if key not in self._truths:
            frames = self.truth.swaps(pair.a.scan, pair.b.scan, pair.plan.texture_source)
            self._truths[key] = {vp: f.rgb for vp, f in frames.items()}
        return self._truths[key]

    def eval_size(self, pair: PairToMeasure) -> tuple[int, int]:
        """The dreamer's resolution (A's own when no dreamer was trained)."""
        if self.size is not None:
            return self.size
        first = read_pano(self.ds.pano_path(pair.a.scan, pair.a.viewpoints[0]))
        return first.shape[:2]

    def dream(self, name: str, pair: PairToMeasure) -> dict[str, np.ndarray]:
        model, ckpt = self.models[name]
        return dream_panoramas(model, self.root, pair.a, pair.b, pair.plan, tuple(ckpt["resolution"]), 8, self.device)

    def candidates(self, pair: PairToMeasure) -> dict[str, dict[str, np.ndarray]]:
        """{candidate: {A's viewpoint: uint8 RGB at A's size}} (learned only with a dreamer)."""
        vps = list(pair.plan.texture_source)
        out = {"identity": {vp: read_pano(self.ds.pano_path(pair.a.scan, vp)) for vp in vps}}
        exported = {vp: read_pano(p) for vp, p in pair.exported.items()}
        for method in ("shading", "transfer"):
            out[method] = exported if pair.method == method else transfer_panoramas(self.root, pair.a, pair.b, pair.plan, method)
        if pair.method == "ked":
            out["learned"] = exported
        elif "full" in self.models:
            out["learned"] = self.dream("full", pair)
        return out

    def classes(self, pair: PairToMeasure, vp: str, size: tuple[int, int]) -> np.ndarray:
        return resize_to(read_classes(self.ds.pano_path(pair.a.scan, vp, "sem")), size, cv2.INTER_NEAREST)

    def measure(self, pairs: list[PairToMeasure], why_no_truth: str | None, examples: int = 0) -> tuple[dict, list[Example]]:
        """Every candidate (and the truth's own spectral peaks and texture consistency) on ``pairs``."""
        scores: dict[str, Scores] = {}
        shown = []
        for k, pair in enumerate(pairs):
            size = self.eval_size(pair)
            truth = self.truths(pair) if why_no_truth is None else None
            named = self.candidates(pair) | ({"truth": truth} if truth is not None else {})
            labels = room_labels(pair.a)
            for vp in pair.plan.texture_source:
                sem, want = self.classes(pair, vp, size), resize_to(truth[vp], size) if truth else None
                for name, images in named.items():
                    scores.setdefault(name, Scores()).add(resize_to(images[vp], size), want, sem, k,
                                                          labels.get(vp, vp), peaks_only=name == "truth")
            if k < examples:
                vp = pair.a.key_nodes[0] if pair.a.key_nodes else next(iter(pair.plan.texture_source))
                images = {"A": named["identity"][vp], "B": read_pano(self.ds.pano_path(pair.b.scan, pair.plan.texture_source[vp]))}
                images |= {name: imgs[vp] for name, imgs in named.items() if name != "identity"}
                shown.append(Example(f"{pair.scan or pair.a.scan} ({pair.a.scan} dressed by {pair.b.scan})", images))
        return {name: sc.summary() for name, sc in scores.items()}, shown

    @torch.no_grad()
    def model_rows(self, pairs: list[PairToMeasure], why_no_truth: str | None, frozen: Frozen, classes: bool = True) -> dict:
        """Per checkpoint, its dreams of the exported pairs afresh: the ablation's table (without
        class maps, only its spectral peaks and the CLIP-like measures)."""
        out = {}
        for name, (model, ckpt) in self.models.items():
            twin = next((done for done in out if same_weights(self.models[done][0], model)), None)
            if twin is not None:  # the snapshot at the ablation's step when that is the last step
                out[name] = dict(out[twin])
                continue
            scores, sem_mae, sem_cos, gen_feats, src_feats = Scores(), [], [], [], []
            size = tuple(ckpt["resolution"])
            for k, pair in enumerate(pairs):
                dreamt = self.dream(name, pair)
                vps = list(dreamt)
                truth = self.truths(pair) if why_no_truth is None else None
                labels = room_labels(pair.a)
                for vp in vps:
                    sem = self.classes(pair, vp, size) if classes else None
                    scores.add(resize_to(dreamt[vp], size), resize_to(truth[vp], size) if truth else None, sem, k,
                               labels.get(vp, vp))
                if frozen.clip is not None:
                    pano_c = to_tensor([resize_to(dreamt[vp], size) for vp in vps], self.device)
                    pano_a = to_tensor([read_pano(self.ds.pano_path(pair.a.scan, vp), size) for vp in vps], self.device)
                    fa = frozen.clip.encode_image(frozen.pano_views(pano_a, HORIZON_VIEWS).flatten(0, 1))
                    fc = frozen.clip.encode_image(frozen.pano_views(pano_c, HORIZON_VIEWS).flatten(0, 1))
                    sem_mae.append(float((fa - fc).abs().mean()))
                    sem_cos.append(float(1 - (fa * fc).sum(1).mean()))
                    gen_feats.append(fc.cpu().numpy())
                    src_feats.append(fa.cpu().numpy())
            row = {"step": int(ckpt.get("step", 0)), **scores.summary()}
            if sem_mae:
                row["semantic_mae"] = float(np.mean(sem_mae))
                row["semantic_cosine_distance"] = float(np.mean(sem_cos))
                row["frechet_clip"] = frechet_distance(np.concatenate(gen_feats), np.concatenate(src_feats))
            out[name] = row
        return out


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    """Whether two models hold the same tensors (then their dreams are the same)."""
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def missing_classes(ds: Dataset, pairs: list[PairToMeasure]) -> str | None:
    """Why the per-class measures cannot run (a panorama without its class map), or None."""
    for p in pairs:
        for scan, vps in ((p.a.scan, p.plan.texture_source), (p.b.scan, set(p.plan.texture_source.values()))):
            absent = [vp for vp in vps if not ds.pano_path(scan, vp, "sem").is_file()]
            if absent:
                missing = ds.pano_path(scan, absent[0], "sem").relative_to(ds.root)  # not the run's own folder name
                return (f"{missing} is missing: the per-class measures and the colour "
                        "transfer need the panoramas' class maps")
    return None


@torch.no_grad()
def evaluate_dreamer(root: Path, houses: int = 4, seed: int = 0, device: str = "cpu", examples: int = 3,
                     panoramas: int | None = None) -> DreamerEvaluation:
    """Swap fidelity of the exported dreamt houses and of held-out pairs, with baselines, and the
    ablation's table, on at most ``panoramas`` of each house (``capped``); {} when there is
    nothing dreamt and no dreamer."""
    root = Path(root)
    ds = Dataset(root)
    m = Measurer(root, device, seed)
    exported = [capped(p, panoramas) for p in exported_pairs(root, houses)]
    if not exported and not m.models:
        return DreamerEvaluation({})
    metrics: dict = {"resolution": list(m.size) if m.size else None}
    shown: list[Example] = []
    heldout = [capped(p, panoramas) for p in heldout_pairs(root, houses, seed)] if m.models else []
    for key, pairs in (("exported", exported), ("heldout", heldout)):
        if not pairs:
            metrics[key] = {"absent": "no generated houses" if key == "exported" else
                            f"needs 2 or more held-out houses with rooms, found {len(ds.houses(['heldout']))}"}
            continue
        no_classes = missing_classes(ds, pairs)
        if no_classes:
            metrics[key] = {"absent": no_classes}
            continue
        scans = sorted({s for p in pairs for s in (p.a.scan, p.b.scan)})
        why = m.truth.available(scans)
        values, ex = m.measure(pairs, why, examples if key == "exported" else 0)
        shown += ex
        metrics[key] = {"houses": len(pairs), "panoramas": sum(len(p.plan.texture_source) for p in pairs),
                        "method": pairs[0].method if key == "exported" else "ked (dreamt afresh)",
                        "ground_truth": "rendered" if why is None else f"absent: {why}", **values}
    if m.models:
        frozen = Frozen()
        clip_path = ds.checkpoint_path("clip")
        if clip_path.is_file():
            from stages.clip.model import load_clip

            frozen.clip = load_clip(clip_path, device)
        pairs = exported or heldout
        classes = missing_classes(ds, pairs) is None
        why = m.truth.available(sorted({s for p in pairs for s in (p.a.scan, p.b.scan)})) if classes else "no class maps"
        metrics["models"] = m.model_rows(pairs, why, frozen, classes) if pairs else {}
    return DreamerEvaluation(metrics, shown)


def compute_dreamer_metrics(root: Path, houses: int = 4, seed: int = 0, device: str = "cpu") -> dict:
    return evaluate_dreamer(root, houses, seed, device, examples=0).metrics
