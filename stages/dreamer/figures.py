"""The dreamer's pictures: image grids of fixed pairs (I_A, I_B and both swaps) and loss curves."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from stages.dreamer.data import to_uint8
from stages.dreamer.model import Dreamer


@torch.no_grad()
def write_figures(model: Dreamer, preview, history: dict, out_dir: Path, prefix: str, step: int) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model.eval()
    pano_a, pano_b, _ = preview
    f_tex_a, f_sem_a = model.E(pano_a)
    f_tex_b, f_sem_b = model.E(pano_b)
    pano_c = model.G(f_tex_b, f_sem_a)
    pano_d = model.G(f_tex_a, f_sem_b)
    model.train(was_training)
    grid = image_grid([pano_a[:, :3], pano_b[:, :3], pano_c, pano_d],
                      ["I_A (semantics)", "I_B (texture)", "I_C = G(f_B^T, f_A^S)", "I_D = G(f_A^T, f_B^S)"],
                      f"{prefix} step {step}")
    ok, png = cv2.imencode(".png", grid[:, :, ::-1])
    (out_dir / f"{prefix}_grid_{step:06d}.png").write_bytes(png.tobytes())
    (out_dir / f"{prefix}_losses.png").write_bytes(loss_curves(history, f"{prefix} losses"))


def image_grid(columns: list[torch.Tensor], labels: list[str], title: str) -> np.ndarray:
    """Rows = pairs, columns = images, with a header of labels; uint8 RGB."""
    cols = [to_uint8(c) for c in columns]
    n, h, w, _ = cols[0].shape
    gap, head = 4, 46
    grid = np.full((head + n * (h + gap), len(cols) * (w + gap), 3), 255, np.uint8)
    # Labels shrink to fit their column (small panoramas); the title has a line of its own.
    widest = max(cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)[0][0] for label in labels)
    scale = min(0.5, (w - 8) / widest)
    for j, col in enumerate(cols):
        x = j * (w + gap)
        cv2.putText(grid, labels[j], (x + 4, 17), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
        for i in range(n):
            y = head + i * (h + gap)
            grid[y : y + h, x : x + w] = col[i]
    cv2.putText(grid, title, (4, 38), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (120, 0, 0), 1, cv2.LINE_AA)
    return grid


def loss_curves(history: dict[str, list[float]], title: str) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in ("rec", "adv", "dec", "tex", "sec", "ins", "alpha", "reg", "total", "d_total") if k in history]
    fig, axes = plt.subplots(2, (len(keys) + 1) // 2, figsize=(3 * ((len(keys) + 1) // 2), 5), squeeze=False)
    for ax, k in zip(axes.flat, keys):
        y = np.asarray(history[k])
        ax.plot(np.arange(1, len(y) + 1), y, lw=0.6, alpha=0.4, color="C0")
        win = max(1, len(y) // 20)
        if win > 1:
            smooth = np.convolve(y, np.ones(win) / win, mode="valid")
            ax.plot(np.arange(win, len(y) + 1), smooth, lw=1.5, color="C1")
        ax.set_title(k, fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
