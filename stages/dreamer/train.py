"""The dreamer's training loop: fit E, G, D and M on pairs of panoramas from different train houses.

Training resumes from the last periodic checkpoint after a kill. The state lives in the task's
scratch folder, which the runner keys by the task's inputs and the config outside the stage's
``resume_across`` fields, so a state found there belongs to this run; each step's sample is drawn
from (seed, step) alone, so a resumed run ends byte-identical to an uninterrupted one. A run
killed part-way may also be restarted with more ``steps``: it goes on from its last checkpoint.
"""
from __future__ import annotations

import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.progress import step_range
from stages.dreamer.config import FIGURES, DreamerConfig
from stages.dreamer.figures import write_figures
from stages.dreamer.losses import Frozen, LossSettings, discriminator_step, generator_step
from stages.dreamer.model import Dreamer, check_resolution, checkpoint_dict
from stages.dreamer.sampler import PanoSampler
from stages.lib.precision import autocast
from stages.lib.training import save_checkpoint


@dataclass
class Run:
    """One training run: the full model, or the ablation without L_reg."""

    tag: str
    steps: int
    settings: LossSettings
    checkpoint: str
    figure_prefix: str
    snapshot_at: int = 0
    """Also keep the weights at this step (the full model, to compare with the ablation)."""


def _resumable(ckpt: dict, run: Run) -> bool:
    """Whether a state in the scratch folder can be continued by ``run``. The folder's key
    already pins the config outside the schedule; what is left is the schedule itself: not past
    this run's end, and the ablation snapshot taken at this run's snapshot step (or still to come)."""
    step = ckpt.get("step", 0)
    if ckpt.get("snapshot") is not None:
        snapshot_ok = ckpt.get("snapshot_at") == run.snapshot_at
    else:
        snapshot_ok = run.snapshot_at == 0 or step < run.snapshot_at
    return ckpt.get("tag") == run.tag and step <= run.steps and snapshot_ok


def fit(params: DreamerConfig, run: Run, sampler: PanoSampler, frozen: Frozen, seed: int,
        device: str, scratch: Path, log) -> tuple[dict, dict[str, bytes]]:
    """Train one model; returns (final checkpoint, figures by relative path)."""
    dev = torch.device(device)
    check_resolution(*params.resolution)
    torch.manual_seed(seed)
    # Channels-last weights make every convolution run channels-last: 13% faster steps on CPU.
    model = Dreamer(params.net()).to(dev, memory_format=torch.channels_last)
    opt_g = torch.optim.Adam(model.generator_parameters(), lr=params.lr, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(model.D.parameters(), lr=params.lr, betas=(0.5, 0.999))
    history: dict[str, list[float]] = {}
    start = 0
    snapshot = None

    resume = scratch / f"{run.tag}.pt"
    if resume.is_file():
        ckpt = torch.load(resume, map_location="cpu", weights_only=True)
        if _resumable(ckpt, run):
            model.load_state_dict(ckpt["model"])
            opt_g.load_state_dict(ckpt["opt_g"])
            opt_d.load_state_dict(ckpt["opt_d"])
            history, start, snapshot = ckpt["history"], ckpt["step"], ckpt.get("snapshot")
            log.info("%s: resuming at step %d", run.tag, start)
    figures_dir = scratch / run.tag
    if start == 0:
        shutil.rmtree(figures_dir, ignore_errors=True)
    for stale in figures_dir.glob("*_grid_*.png"):
        # Grids from after the checkpoint are drawn again, identically, as training replays.
        if int(stale.stem.rsplit("_", 1)[1]) > start:
            stale.unlink()

    # The grid shows the same pairs at every step, so that grids of one run compare.
    preview = sampler.pairs(np.random.default_rng([seed, 1 << 30]), params.grid_pairs, dev)
    use_ins = run.settings.use_ins and frozen.speaker is not None
    t0 = time.perf_counter()
    for step in step_range(start, run.steps, f"train-dreamer ({run.tag})"):
        rng = np.random.default_rng([seed, step])
        pano_a, pano_b, _ = sampler.pairs(rng, params.batch, dev)
        trajectories = sampler.trajectories(rng, params.ins_trajectories, dev) if use_ins else []

        # Generator side: E, G, M under eq. 8; D is only read.
        model.D.requires_grad_(False)
        with autocast(dev):
            g = generator_step(model, pano_a, pano_b, run.settings, frozen, trajectories)
        opt_g.zero_grad(set_to_none=True)
        g.losses["total"].backward()
        opt_g.step()
        model.D.requires_grad_(True)

        # Discriminator side: real panoramas against the reconstructions and both swaps.
        with autocast(dev):
            d = discriminator_step(model, g, run.settings)
        opt_d.zero_grad(set_to_none=True)
        d["d_total"].backward()
        opt_d.step()

        for k, v in {**g.losses, **d}.items():
            history.setdefault(k, []).append(float(v.detach()))
        done = step + 1
        if done == run.snapshot_at:
            snapshot = {k: v.detach().clone() for k, v in model.state_dict().items()}
        if done % params.image_every == 0 or done == run.steps:
            write_figures(model, preview, history, figures_dir, run.figure_prefix, done)
        if done % params.checkpoint_every == 0 and done < run.steps:
            save_checkpoint(_checkpoint(model, opt_g, opt_d, params, run, done, history, snapshot), resume)
        if done % max(1, run.steps // 10) == 0:
            log.info("%s step %d/%d: %s (%.2f s/step)", run.tag, done, run.steps,
                     ", ".join(f"{k} {history[k][-1]:.3f}" for k in ("rec", "adv", "dec", "tex", "sec", "ins", "alpha")),
                     (time.perf_counter() - t0) / max(1, done - start))

    final = _checkpoint(model, opt_g, opt_d, params, run, run.steps, history, snapshot)
    figures = {f"{FIGURES}/{p.name}": p.read_bytes() for p in sorted(figures_dir.glob("*.png"))}
    return final, figures


def _checkpoint(model, opt_g, opt_d, params: DreamerConfig, run: Run, step: int, history, snapshot) -> dict:
    return checkpoint_dict(
        model, tag=run.tag, step=step, config=params.model_dump(mode="json"),
        settings={k: list(v) if isinstance(v, tuple) else v for k, v in asdict(run.settings).items()},
        resolution=list(params.resolution), opt_g=opt_g.state_dict(), opt_d=opt_d.state_dict(),
        history=history, snapshot=snapshot, snapshot_at=run.snapshot_at if snapshot is not None else 0,
    )
