"""The dreamer: its dreams against ground-truth swaps and three baselines, its ablation, its last
image grids and loss curves."""
from __future__ import annotations

import io

import cv2
import numpy as np
import torch

from schemas.layout import LAYOUT
from stages.dreamer.data import to_tensor
from stages.dreamer.figures import image_grid
from stages.dreamer.metrics import CANDIDATES, MODELS, evaluate_dreamer
from stages.qa import report as html
from stages.qa.builder import Report, section, table

# (key, label, which way is better): the rows of the fidelity tables.
FIDELITY_ROWS = (
    ("psnr", "PSNR against the truth, dB", "higher"),
    ("ssim", "SSIM against the truth", "higher"),
    ("colour_distance", "colour distance per class (Lab W2)", "lower"),
    ("structure", "structure (edge F1 against the truth)", "higher"),
    ("texture_distance", "texture distance per class (oriented gradient energy)", "lower"),
    ("texture_gap", "texture consistency gap (fixed judge)", "truth's"),
    ("nyquist_peak", "spectral peak at Nyquist (checkerboard)", "truth's"),
    ("period4_peak", "spectral peak at period 4", "truth's"),
)
MODEL_ROWS = ("step", "alpha_last", "psnr", "colour_distance", "structure", "texture_distance", "nyquist_peak", "texture_gap",
              "semantic_mae", "frechet_clip")
SHOWN = ("A", "B", "learned", "shading", "transfer", "truth")
SHOWN_LABELS = {"A": "A (semantics; identity)", "B": "B's source view (texture)", "learned": "learned dreamer",
                "shading": "A's shading, B's colour", "transfer": "colour transfer", "truth": "ground truth"}


def build(r: Report) -> dict:
    images = _figures(r)
    root = r.data.ds.root
    evaluation = evaluate_dreamer(root, r.params.dreamer_houses, r.seed, r.device, examples=r.params.panorama_houses,
                                  panoramas=r.params.dreamer_panoramas)
    values = evaluation.metrics
    if not values:
        r.metrics["dreamer"] = None
        return section("dreamer", "Dreamer", absent=f"No {LAYOUT.checkpoint_path('dreamer')} and no generated houses (train-dreamer and dream have not run).",
                       images=images)
    for name, row in values.get("models", {}).items():
        row["alpha_last"] = _alpha_last(root / MODELS[name])
    r.metrics["dreamer"] = values
    tables, notes = [], [
        "Ground truth: house A's geometry, lights and camera rendered with the wall, floor, ceiling and object "
        "materials of the room of house B whose view dressed the panorama (Algorithm 1's choice). Every image is "
        f"compared at the dreamer's resolution ({_size(values)}). Baselines on the same panoramas: identity (A "
        "unchanged), colour transfer (per semantic class, A's Lab statistics matched to B's view's) and shading "
        "(per semantic class, A's luma over its class mean times B's view's class mean colour). The texture "
        "distance compares, per class, the mean and spread of oriented gradient energies at 3 scales inside the "
        "class (0 is the truth's texture; a flat fill of the right colour scores far).",
    ]
    for key, title in (("exported", "exported dreamt houses"), ("heldout", "held-out pairs, dreamt afresh")):
        block = values.get(key, {})
        if "absent" in block:
            notes.append(f"Fidelity on {title}: not measured ({block['absent']}).")
            continue
        caption = (f"Swap fidelity on the {title}: {block['houses']} houses, {block['panoramas']} panoramas, "
                   f"dreamt by {block['method']}; ground truth {block['ground_truth']}")
        cols = [c for c in (*CANDIDATES, "truth") if isinstance(block.get(c), dict)]
        rows = [[label, better, *[block[c].get(k) for c in cols]] for k, label, better in FIDELITY_ROWS
                if any(k in block[c] for c in cols)]
        tables.append(table(["measure", "better", *cols], rows, caption))
    models = values.get("models", {})
    if models:
        tables.append(table(["checkpoint", *MODEL_ROWS], [[name, *[row.get(k) for k in MODEL_ROWS]] for name, row in models.items()],
                            "Each checkpoint dreams the exported pairs afresh (the ablation: full model, its weights at the "
                            "ablation's step, the model without L_reg); alpha_last is eq. 7's alpha over its last 10% of steps"))
    rows, grid = _examples(r, evaluation.examples)
    if grid is not None:
        images.insert(0, r.plot("dreamer_truth_grid", grid, "Each row: " + ", ".join(SHOWN_LABELS[k] for k in SHOWN) + "."))
    return section("dreamer", "Dreamer", tables=tables, notes=notes, images=images,
                   pano_headers=[SHOWN_LABELS[k] for k in SHOWN] if rows else [], pano_rows=rows)


def _size(values: dict) -> str:
    res = values.get("resolution")
    return f"{res[1]}x{res[0]}" if res else "the source panoramas' size"


def _alpha_last(path) -> float | None:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    alpha = (ckpt.get("history") or {}).get("alpha")
    return float(np.mean(alpha[-max(1, len(alpha) // 10):])) if alpha else None


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img[:, :, ::-1])
    return buf.tobytes()


def _examples(r: Report, examples) -> tuple[list, bytes | None]:
    """Rows of thumbnails for the page, and one grid of the same at full size for qa/*.png."""
    rows, columns = [], {k: [] for k in SHOWN}
    for ex in examples:
        row = []
        for k in SHOWN:
            img = ex.images.get(k)
            png = html.thumbnail(io.BytesIO(_png(img)), r.params.thumbnail_width) if img is not None else None
            row.append({"uri": html.data_uri(png) if png else None, "caption": ex.label if k == "A" else ""})
        rows.append(row)
        if all(ex.images.get(k) is not None for k in SHOWN):
            size = ex.images["A"].shape[:2]
            for k in SHOWN:
                img = ex.images[k]
                columns[k].append(img if img.shape[:2] == size else cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA))
    if not columns["A"] or len({c.shape for c in columns["A"]}) != 1:
        return rows, None
    grid = image_grid([to_tensor(columns[k]) for k in SHOWN], [SHOWN_LABELS[k] for k in SHOWN], "dreams beside their ground truth")
    return rows, _png(grid)


def _figures(r: Report) -> list[dict]:
    """Per training run (the full model, the ablation): its last image grid and its losses."""
    figures = r.data.ds.dreamer_figures_dir
    images = []
    for tag, label in (("full", "full model"), ("noreg", "without L_reg")):
        grids = sorted(figures.glob(f"{tag}_grid_*.png"))
        png = html.thumbnail(grids[-1], r.params.grid_width) if grids else None
        if png:
            step = int(grids[-1].stem.rsplit("_", 1)[1])
            images.append(r.plot(f"dreamer_{tag}_grid", png,
                                 f"{label}, step {step}: each row I_A, I_B, I_C = G([f_B^T, f_A^S]) "
                                 "(B's texture on A's semantics), I_D = G([f_A^T, f_B^S])."))
        losses = figures / f"{tag}_losses.png"
        if losses.is_file():
            images.append(r.plot(f"dreamer_{tag}_losses", losses.read_bytes(), f"{label}: training losses."))
    return images
