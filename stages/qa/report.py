"""Plots (matplotlib, Agg) and the single-page HTML report (jinja2, images inlined as base64 PNG)."""
from __future__ import annotations

import base64
import io
import math
from pathlib import Path

import numpy as np

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
SOURCE_COLOR, GENERATED_COLOR, REFERENCE_COLOR = "#1f77b4", "#ff7f0e", "#444444"


def _figure(width: float = 6.4, height: float = 3.4):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, height), dpi=100)
    return fig, ax


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    # No timestamps in the PNG, so that a rerun writes the same bytes.
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def histogram(series: dict[str, np.ndarray], xlabel: str, title: str, refs: dict[str, float] | None = None,
              bins=None, integer: bool = False) -> bytes:
    """Overlaid normalised histograms of each series, with vertical reference lines."""
    fig, ax = _figure()
    data = [np.asarray(v, dtype=np.float64) for v in series.values() if len(v)]
    if data and bins is None:
        # The range covers the references too, so that their lines and the bars share one axis.
        allv = np.concatenate(data + [np.asarray(list((refs or {}).values()), dtype=np.float64)])
        lo, hi = float(allv.min()), float(allv.max())
        if integer:
            bins = np.arange(math.floor(lo) - 0.5, math.ceil(hi) + 1.5)
        else:
            pad = 0.5 if hi - lo < 1e-6 else 0.0
            bins = np.linspace(lo - pad, hi + pad, 40)
    colors = [SOURCE_COLOR, GENERATED_COLOR, "#2ca02c", "#9467bd"]
    for (label, values), color in zip(series.items(), colors):
        if len(values):
            ax.hist(values, bins=bins, density=True, alpha=0.55, color=color, label=f"{label} (n={len(values)})")
    for k, (label, x) in enumerate((refs or {}).items()):
        ax.axvline(x, color=REFERENCE_COLOR, linestyle=["--", ":", "-."][k % 3], linewidth=1.2, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("share")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return _png(fig)


def bar_chart(values: dict[str, dict[str, float]], xlabel: str, title: str) -> bytes:
    """Horizontal bars, one row per key of ``values``, one bar per series inside each row."""
    rows = list(values)
    series = sorted({k for v in values.values() for k in v})
    fig, ax = _figure(6.4, 0.5 + 0.32 * len(rows) * max(1, len(series)))
    height = 0.8 / max(1, len(series))
    colors = [SOURCE_COLOR, GENERATED_COLOR, "#2ca02c", "#9467bd"]
    for k, name in enumerate(series):
        ys = np.arange(len(rows)) + k * height
        ax.barh(ys, [values[r].get(name, 0.0) for r in rows], height=height, color=colors[k % 4], label=name)
    ax.set_yticks(np.arange(len(rows)) + height * (len(series) - 1) / 2, rows, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    if len(series) > 1:
        ax.legend(fontsize=8)
    return _png(fig)


def graph_map(graph, rooms: dict | None, title: str) -> bytes:
    """Top-down view of a house's graph: edges, viewpoints coloured by partition room, key nodes."""
    fig, ax = _figure(5.0, 4.2)
    pos = graph.positions
    for a, b, _ in graph.edges():
        i, j = graph.index[a], graph.index[b]
        ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="#bbbbbb", linewidth=0.8, zorder=1)
    label = np.full(graph.n, -1)
    keys = np.zeros(graph.n, dtype=bool)
    if rooms:
        for k, members in enumerate(rooms.get("rooms", [])):
            for vp in members:
                if vp in graph.index:
                    label[graph.index[vp]] = k
        for vp in rooms.get("key_nodes", []):
            if vp in graph.index:
                keys[graph.index[vp]] = True
    ax.scatter(pos[:, 0], pos[:, 1], c=label, cmap="tab20", s=22, zorder=2, edgecolors="k", linewidths=0.3)
    if keys.any():
        ax.scatter(pos[keys, 0], pos[keys, 1], marker="*", s=140, c="gold", edgecolors="k", linewidths=0.6,
                   zorder=3, label="key nodes")
        ax.legend(fontsize=8, loc="best")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    return _png(fig)


def thumbnail(path: Path, width: int) -> bytes | None:
    """An image (a panorama, a grid) scaled to ``width`` as PNG bytes, or None when it cannot be read."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im = im.convert("RGB")
            h = max(1, round(im.height * width / im.width))
            buf = io.BytesIO()
            im.resize((width, h), Image.Resampling.LANCZOS).save(buf, format="PNG", optimize=True)
            return buf.getvalue()
    except (OSError, UnidentifiedImageError):
        return None


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def render_html(context: dict) -> str:
    from jinja2 import Environment, FileSystemLoader, StrictUndefined, select_autoescape

    env = Environment(loader=FileSystemLoader(TEMPLATE_DIR), autoescape=select_autoescape(["html", "j2"]),
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    return env.get_template("report.html.j2").render(**context)


def _num(value, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        if value != value:
            return "—"
        return f"{value:,.{digits}f}" if abs(value) < 1e6 else f"{value:,.0f}"
    return str(value)
