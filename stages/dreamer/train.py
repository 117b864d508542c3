"""Stage ``train-dreamer``: fit E, G, D and M on pairs of panoramas from different train houses.

One task, "dreamer", trains the full model (eq. 8) and then, when ``ablation_steps`` > 0, the
same model without L_reg for the ablation of the QA report. Training resumes from the last
periodic checkpoint after a kill: the state lives in the task's scratch folder (the runner wipes
a task's staging directory when the task starts again, but keeps its scratch folder while the
inputs and the config outside ``resume_across`` are unchanged), and each step's sample is drawn
from (seed, step) alone, so a resumed run ends byte-identical to an uninterrupted one. So a run
killed part-way may also be restarted with more ``steps``: it goes on from its last checkpoint.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pipeline.files import TMP_SUFFIX
from pipeline.progress import step_range
from pipeline.stage import Stage, TaskContext
from schemas.errors import DataError
from schemas.house import houses_in_splits
from schemas.r2r import load_r2r
from stages.clip.train import CHECKPOINT as CLIP_CHECKPOINT
from stages.dreamer.data import load_house, pano_path, read_pano, to_tensor, to_uint8
from stages.dreamer.losses import (HORIZON_VIEWS, Frozen, LossSettings, Trajectory, discriminator_step,
                                   generator_step)
from stages.dreamer.model import Dreamer, DreamerNetConfig, check_resolution, checkpoint_dict
from stages.speaker.train import CHECKPOINT as SPEAKER_CHECKPOINT

CHECKPOINT = "checkpoints/dreamer.pt"
ABLATION_CHECKPOINT = "checkpoints/dreamer_noreg.pt"
FULL_AT_ABLATION = "checkpoints/dreamer/full_at_ablation.pt"
FIGURES = "checkpoints/dreamer"
SOURCE_EPISODES = "annotations/R2R_source.json"


class DreamerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    steps: int = Field(3000, ge=1, description="Optimiser steps of the full model.")
    batch: int = Field(4, ge=2, description="Pairs (I_A, I_B) per step; M's batch norm needs at least 2.")
    lr: float = Field(2e-4, gt=0, description="Adam learning rate of E, G, M and D (betas 0.5, 0.999).")
    resolution: tuple[int, int] = Field((256, 512), description="Panorama height, width the dreamer trains and dreams at (multiples of 16).")
    lambda_rec: float = Field(10.0, description="lambda_1 of eq. 8 (reconstruction).")
    lambda_adv: float = Field(1.0, description="lambda_2 of eq. 8 (adversarial).")
    lambda_dec: float = Field(1.0, description="lambda_3 of eq. 8 (decomposition).")
    lambda_reg: float = Field(1.0, description="lambda_4 of eq. 8 (the reweighted regularisers).")
    use_tex: bool = Field(True, description="Texture consistency L_tex (eq. 4) in L_reg.")
    use_sec: bool = Field(True, description="Semantic consistency L_sec (eq. 5) in L_reg; needs the CLIP-like encoder.")
    use_ins: bool = Field(True, description="Instruction consistency L_ins (eq. 6) in L_reg; needs the speaker.")
    reweight: bool = Field(True, description="Scale L_reg by alpha of eq. 7 (off: alpha = 1).")
    sec_views: list[int] = Field(list(HORIZON_VIEWS), description="Which of the 36 views L_sec compares.")
    ins_trajectories: int = Field(2, ge=1, description="Seed episodes per step for L_ins.")
    image_every: int = Field(500, ge=1, description="N: write an image grid and the loss curves every N steps.")
    checkpoint_every: int = Field(250, ge=1, description="Steps between resumable checkpoints.")
    grid_pairs: int = Field(4, ge=1, description="Pairs (rows) in each image grid.")
    ablation_steps: int = Field(500, ge=0, description="Steps of the model without L_reg for the ablation (0: none).")
    channels: tuple[int, int, int] = Field((32, 64, 128), description="Channels of E's and G's three stride-2 stages.")
    sem_channels: int = Field(8, ge=1, description="Channels of the semantic code f^S (deep, narrow).")
    sem_blocks: int = Field(1, ge=0, description="Residual blocks of E's semantic branch.")
    tex_branch: tuple[int, int, int] = Field((16, 32, 64), description="Channels of the texture branch's first three convolutions.")
    tex_channels: int = Field(256, ge=8, description="Channels of the texture code f^T (shallow, wide).")
    tex_rows: int = Field(4, ge=1, description="Elevation bands of f^T.")
    dec_blocks: int = Field(1, ge=0, description="Residual blocks of G at stride 8.")
    tex_dim: int = Field(128, ge=2, description="Size of M's global texture vector.")
    disc_channels: tuple[int, int, int] = Field((32, 64, 128), description="Channels of D's three stride-2 stages.")
    clip_checkpoint: str = Field(CLIP_CHECKPOINT, description="The frozen CLIP-like encoder, relative to the dataset.")
    speaker_checkpoint: str = Field(SPEAKER_CHECKPOINT, description="The frozen speaker, relative to the dataset.")

    def net(self) -> DreamerNetConfig:
        return DreamerNetConfig(
            channels=tuple(self.channels), sem_channels=self.sem_channels, sem_blocks=self.sem_blocks,
            tex_branch=tuple(self.tex_branch), tex_channels=self.tex_channels, tex_rows=self.tex_rows, dec_blocks=self.dec_blocks,
            tex_dim=self.tex_dim, disc_channels=tuple(self.disc_channels),
        )

    def settings(self, regularise: bool = True) -> LossSettings:
        return LossSettings(
            lambda_rec=self.lambda_rec, lambda_adv=self.lambda_adv, lambda_dec=self.lambda_dec,
            lambda_reg=self.lambda_reg, use_tex=self.use_tex and regularise, use_sec=self.use_sec and regularise,
            use_ins=self.use_ins and regularise, reweight=self.reweight, sec_views=tuple(self.sec_views),
        )


# Fields that change neither the model nor the sample sequence: a run may resume across them.
SCHEDULE_ONLY = frozenset({"steps", "image_every", "checkpoint_every", "ablation_steps", "grid_pairs"})


class PanoSampler:
    """Pairs of panoramas from different train houses, and seed episodes for L_ins."""

    def __init__(self, root: Path, resolution: tuple[int, int], episodes: bool = False, tokenizer=None,
                 max_tokens: int | None = None):
        self.root = root
        self.size = tuple(resolution)
        self.scans = houses_in_splits(root, ["train"])
        if len(self.scans) < 2:
            raise DataError(root / "houses", "-", "split", f"the dreamer needs 2 or more train houses, found {len(self.scans)}")
        self.houses = {s: load_house(root, s, with_rooms=False) for s in self.scans}
        self.viewpoints = {s: h.viewpoints for s, h in self.houses.items()}
        self.episodes = []
        if episodes:
            path = root / SOURCE_EPISODES
            train = set(self.scans)
            # One entry per instruction, so that every instruction is equally likely.
            episodes = [(i, ep) for i, ep in enumerate(load_r2r(path)) if ep.scan in train]
            known = {s: set(h.positions) for s, h in self.houses.items()}
            for i, ep in episodes:  # now, not hours into training when a step first draws it
                unknown = [k for k, vp in enumerate(ep.path) if vp not in known[ep.scan]]
                if unknown:
                    raise DataError(path, i, f"path[{unknown[0]}]",
                                    f"viewpoint {ep.path[unknown[0]]!r} is not in {ep.scan}'s connectivity")
            self.episodes = [(ep, text) for _, ep in episodes for text in ep.instructions]
            if not self.episodes:
                raise DataError(path, "-", "scan", "no seed episode lies in a train house (L_ins needs some)")
        self.tokenizer = tokenizer
        self.max_tokens = max_tokens

    def load(self, scan: str, vps: list[str], device) -> torch.Tensor:
        return to_tensor([read_pano(pano_path(self.root, scan, vp), self.size) for vp in vps], device)

    def _other_house(self, rng: np.random.Generator, a: int) -> int:
        b = int(rng.integers(len(self.scans) - 1))
        return b + (b >= a)

    def pairs(self, rng: np.random.Generator, n: int, device) -> tuple[torch.Tensor, torch.Tensor, list]:
        picks = []
        for _ in range(n):
            a = int(rng.integers(len(self.scans)))
            b = self._other_house(rng, a)
            sa, sb = self.scans[a], self.scans[b]
            picks.append((sa, self.viewpoints[sa][rng.integers(len(self.viewpoints[sa]))],
                          sb, self.viewpoints[sb][rng.integers(len(self.viewpoints[sb]))]))
        a = torch.cat([self.load(sa, [va], device) for sa, va, _, _ in picks])
        b = torch.cat([self.load(sb, [vb], device) for _, _, sb, vb in picks])
        return a, b, picks

    def trajectories(self, rng: np.random.Generator, n: int, device) -> list[Trajectory]:
        from stages.speaker.data import trajectory_inputs

        out = []
        for _ in range(n):
            ep, text = self.episodes[rng.integers(len(self.episodes))]
            b = self.scans[self._other_house(rng, self.scans.index(ep.scan))]
            vb = self.viewpoints[b][rng.integers(len(self.viewpoints[b]))]
            view_ix, angles = trajectory_inputs(self.houses[ep.scan].positions, ep.path, ep.heading)
            tokens = self.tokenizer.encode(text, self.max_tokens)
            out.append(Trajectory(
                panos=self.load(ep.scan, list(ep.path), device),
                view_index=torch.from_numpy(view_ix).to(device),
                angle_feats=torch.from_numpy(angles).to(device),
                tokens=torch.tensor(tokens, dtype=torch.long, device=device),
                texture_source=self.load(b, [vb], device),
            ))
        return out


def load_frozen(root: Path, params: DreamerConfig, device) -> Frozen:
    """The frozen CLIP-like encoder and speaker, for the regularisers that are switched on."""
    frozen = Frozen()
    for needed, rel, what in ((params.use_sec or params.use_ins, params.clip_checkpoint, "CLIP-like encoder"),
                              (params.use_ins, params.speaker_checkpoint, "speaker")):
        if needed and not (root / rel).is_file():
            raise DataError(root / rel, "-", None, f"the {what} checkpoint is missing (train it first, "
                            "or switch the regularisers that need it off)")
    if params.use_sec or params.use_ins:
        from stages.clip.model import load_clip

        frozen.clip = load_clip(root / params.clip_checkpoint, device)
    if params.use_ins:
        from stages.speaker.model import load_speaker

        frozen.speaker = load_speaker(root / params.speaker_checkpoint, device)
    return frozen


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


def _autocast(device: torch.device):
    if device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def _save_atomic(obj, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + TMP_SUFFIX)
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _resumable(ckpt: dict, params: DreamerConfig, run: Run) -> bool:
    mine = {k: v for k, v in params.model_dump(mode="json").items() if k not in SCHEDULE_ONLY}
    theirs = {k: v for k, v in ckpt.get("config", {}).items() if k not in SCHEDULE_ONLY}
    step = ckpt.get("step", 0)
    # The snapshot for the ablation must be the one at this run's snapshot step, or still to come.
    if ckpt.get("snapshot") is not None:
        snapshot_ok = ckpt.get("snapshot_at") == run.snapshot_at
    else:
        snapshot_ok = run.snapshot_at == 0 or step < run.snapshot_at
    return mine == theirs and ckpt.get("tag") == run.tag and step <= run.steps and snapshot_ok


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
        if _resumable(ckpt, params, run):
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
        with _autocast(dev):
            g = generator_step(model, pano_a, pano_b, run.settings, frozen, trajectories)
        opt_g.zero_grad(set_to_none=True)
        g.losses["total"].backward()
        opt_g.step()
        model.D.requires_grad_(True)

        # Discriminator side: real panoramas against the reconstructions and both swaps.
        with _autocast(dev):
            d = discriminator_step(model, g)
        opt_d.zero_grad(set_to_none=True)
        d["d_total"].backward()
        opt_d.step()

        for k, v in {**g.losses, **d}.items():
            history.setdefault(k, []).append(float(v.detach()))
        done = step + 1
        if done == run.snapshot_at:
            snapshot = {k: v.detach().clone() for k, v in model.state_dict().items()}
        if done % params.image_every == 0 or done == run.steps:
            _write_figures(model, preview, history, figures_dir, run.figure_prefix, done)
        if done % params.checkpoint_every == 0 and done < run.steps:
            _save_atomic(_checkpoint(model, opt_g, opt_d, params, run, done, history, snapshot), resume)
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


@torch.no_grad()
def _write_figures(model: Dreamer, preview, history: dict, out_dir: Path, prefix: str, step: int) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model.eval()
    pano_a, pano_b, _ = preview
    f_tex_a, f_sem_a = model.E(pano_a)
    f_tex_b, f_sem_b = model.E(pano_b)
    pano_c = model.G(f_tex_b, f_sem_a)
    pano_d = model.G(f_tex_a, f_sem_b)
    model.train(was_training)
    grid = image_grid([pano_a, pano_b, pano_c, pano_d],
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


class TrainDreamerStage(Stage):
    name = "train-dreamer"
    config_key = "dreamer"
    reads = "houses, connectivity and panoramas of train houses, seed episodes, clip.pt, speaker.pt"
    writes = "checkpoints/dreamer.pt, checkpoints/dreamer_noreg.pt, checkpoints/dreamer/*.png"
    parallel = False
    resume_across = SCHEDULE_ONLY
    params: DreamerConfig

    def tasks(self, root: Path) -> list[str]:
        return ["dreamer"]

    def inputs(self, root: Path, task: str) -> list[Path]:
        files = []
        # Train houses only: generated houses written later must not make this task stale.
        for scan in houses_in_splits(root, ["train"]) if (root / "houses").is_dir() else []:
            files += [root / "houses" / f"{scan}.json", root / "connectivity" / f"{scan}_connectivity.json"]
            files.extend(sorted((root / "panos" / scan).glob("*.rgb.jpg")))
        p = self.params
        if p.use_sec or p.use_ins:
            files.append(root / p.clip_checkpoint)
        if p.use_ins:
            files += [root / p.speaker_checkpoint, root / SOURCE_EPISODES]
        return files

    def runs(self) -> list[Run]:
        p = self.params
        runs = [Run("dreamer", p.steps, p.settings(), CHECKPOINT, "full",
                    snapshot_at=p.ablation_steps if 0 < p.ablation_steps <= p.steps else 0)]
        if p.ablation_steps:
            runs.append(Run("noreg", p.ablation_steps, p.settings(regularise=False), ABLATION_CHECKPOINT, "noreg"))
        return runs

    def run(self, ctx: TaskContext) -> dict[str, float]:
        p = self.params
        frozen = load_frozen(ctx.root, p, ctx.device)
        speaker = frozen.speaker
        sampler = PanoSampler(ctx.root, p.resolution, episodes=p.use_ins,
                              tokenizer=speaker.tokenizer if speaker is not None else None,
                              max_tokens=speaker.cfg.max_len if speaker is not None else None)
        scratch = ctx.scratch
        stats: dict[str, float] = {}
        for run in self.runs():
            final, figures = fit(p, run, sampler, frozen, ctx.seed, ctx.device, scratch, ctx.log)
            snapshot = final.pop("snapshot")
            torch.save(final, ctx.output(run.checkpoint))
            if snapshot is not None:
                torch.save({**checkpoint_dict_from(final, snapshot), "step": run.snapshot_at}, ctx.output(FULL_AT_ABLATION))
            for rel, data in figures.items():
                ctx.write_bytes(rel, data)
            hist = final["history"]
            stats[f"{run.tag}_steps"] = run.steps
            for k in ("rec", "total"):
                tail = hist[k][-max(1, run.steps // 10):]
                stats[f"{run.tag}_{k}_last"] = round(float(np.mean(tail)), 4)
            stats[f"{run.tag}_rec_first"] = round(float(np.mean(hist["rec"][: max(1, run.steps // 10)])), 4)
        ctx.write_json(f"{FIGURES}/history.json", {"note": "per-step losses are inside the checkpoints"} | stats)
        return stats


def checkpoint_dict_from(final: dict, weights: dict) -> dict:
    """A weights-only checkpoint sharing ``final``'s config, for a snapshot of the same model."""
    keep = ("kind", "net", "tag", "config", "settings", "resolution")
    return {**{k: final[k] for k in keep}, "model": weights}
