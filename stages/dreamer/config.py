"""The dreamer's config section and where its outputs go (shared by training, dreaming and QA)."""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from schemas.layout import LAYOUT
from stages.dreamer.losses import HORIZON_VIEWS, LossSettings
from stages.dreamer.model import DreamerNetConfig

# Relative to the dataset root, as strings: config defaults and ctx.output names.
CHECKPOINT = str(LAYOUT.checkpoint_path("dreamer"))
ABLATION_CHECKPOINT = str(LAYOUT.checkpoint_path("dreamer_noreg"))
FULL_AT_ABLATION = str(LAYOUT.dreamer_at_ablation_path)
FIGURES = str(LAYOUT.dreamer_figures_dir)
SOURCE_EPISODES = str(LAYOUT.source_r2r_path)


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
    sem_stride: Literal[2, 4, 8] = Field(4, description="Downsampling of the semantic code f^S (4, 2: two, four times the resolution of 8).")
    upsample: Literal["shuffle", "resize"] = Field("resize", description="G's upsampling: pixel shuffle, or bilinear then a convolution (no checkerboard).")
    tex_every_stage: bool = Field(False, description="f^T also biases every later stage of G and its RGB output, per elevation band.")
    decoder: Literal["synth", "modulate"] = Field("modulate", description="G's output: the image, or per-pixel affine colour on A's standardised luminance (f^S carries it), so edges stay A's.")
    colour_stats: bool = Field(True, description="f^T also carries each elevation band's RGB mean and spread, and a modulating G matches its output's to them.")
    class_stats: bool = Field(True, description="Match colour per semantic class, not per elevation band: f^T carries B's per-class RGB statistics, f^S A's class map (needs the panoramas' .sem.png).")
    gan_loss: Literal["bce", "lsgan"] = Field("lsgan", description="Adversarial terms: KED's log losses, or least squares (keeps eq. 7's alpha in [0, 1]).")
    clip_checkpoint: str = Field(str(LAYOUT.checkpoint_path("clip")), description="The frozen CLIP-like encoder, relative to the dataset.")
    speaker_checkpoint: str = Field(str(LAYOUT.checkpoint_path("speaker")), description="The frozen speaker, relative to the dataset.")

    def net(self) -> DreamerNetConfig:
        return DreamerNetConfig(
            channels=tuple(self.channels), sem_channels=self.sem_channels, sem_blocks=self.sem_blocks,
            tex_branch=tuple(self.tex_branch), tex_channels=self.tex_channels, tex_rows=self.tex_rows, dec_blocks=self.dec_blocks,
            tex_dim=self.tex_dim, disc_channels=tuple(self.disc_channels), sem_stride=self.sem_stride,
            upsample=self.upsample, tex_every_stage=self.tex_every_stage, decoder=self.decoder,
            colour_stats=self.colour_stats, class_stats=self.class_stats,
        )

    def settings(self, regularise: bool = True) -> LossSettings:
        return LossSettings(
            lambda_rec=self.lambda_rec, lambda_adv=self.lambda_adv, lambda_dec=self.lambda_dec,
            lambda_reg=self.lambda_reg, use_tex=self.use_tex and regularise, use_sec=self.use_sec and regularise,
            use_ins=self.use_ins and regularise, reweight=self.reweight, sec_views=tuple(self.sec_views),
            gan_loss=self.gan_loss,
        )


# Fields that change neither the model nor the sample sequence: a run may resume across them.
SCHEDULE_ONLY = frozenset({"steps", "image_every", "checkpoint_every", "ablation_steps", "grid_pairs"})


