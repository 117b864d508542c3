"""KED's objectives (eqs. 1-8), one function each, and the generator and discriminator steps.

Conventions (see ``model.Discriminator``): D gives a score of "generated". With
``gan_loss="bce"`` it is a logit, KED's -log D(x) is softplus(-logit) and -log(1 - D(x)) is
softplus(logit). Eqs. 2 and 3 list only D's terms on generated images; the term on real images,
-log(1 - D(I)), is the other half of the same binary cross-entropy and is what lets D tell the
two apart at all, so D's loss has it. With ``gan_loss="lsgan"`` (Mao et al. 2017) the same terms
are squared distances of the score from its target (1 for generated, 0 for real): -log(1 - D(x))
becomes D(x)^2 and -log D(x) becomes (D(x) - 1)^2.

Why both: eq. 7's alpha = 1 - (L_adv + L_dec) / 2 assumes the adversarial terms lie in [0, 1].
Log losses do not: at the GAN's equilibrium (D unsure, D(x) = 1/2) each term is log 2, L_dec has
two, and alpha = 1 - 3 log 2 / 2 < 0 is clamped to 0, so L_reg is off. Least-squares terms are
1/4 each there, and alpha = 1 - 3/8 = 0.625.

I_C = G([f_B^T, f_A^S]) has B's texture and A's semantics (as eqs. 4, 5 and Algorithm 1 use
it; eq. 3 prints the labels the other way round) and I_D = G([f_A^T, f_B^S]).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from stages.dreamer.model import Dreamer, with_classes
from stages.lib.text import PAD_ID

HORIZON_VIEWS = tuple(range(12, 24))
"""The 12 views at elevation 0 (view index 12*e + h with e = 1)."""


@dataclass
class LossSettings:
    """The lambdas of eq. 8 and the ablation switches of eq. 7."""

    lambda_rec: float = 10.0
    lambda_adv: float = 1.0
    lambda_dec: float = 1.0
    lambda_reg: float = 1.0
    use_tex: bool = True
    use_sec: bool = True
    use_ins: bool = True
    reweight: bool = True
    """alpha of eq. 7; off means alpha = 1."""
    sec_views: tuple[int, ...] = HORIZON_VIEWS
    """Which of the 36 perspective views L_sec compares."""
    gan_loss: str = "bce"
    """The adversarial terms' form: "bce" (KED's log losses) or "lsgan" (least squares)."""


GAN_LOSSES = ("bce", "lsgan")


def generated_loss(scores: torch.Tensor, kind: str) -> torch.Tensor:
    """-log(1 - D(x)): how generated D finds x (what G lowers on its outputs, D on real images)."""
    scores = scores.float()
    return F.softplus(scores).mean() if kind == "bce" else scores.square().mean()


def real_loss(scores: torch.Tensor, kind: str) -> torch.Tensor:
    """-log D(x): how real D finds x (what D lowers on generated images)."""
    scores = scores.float()
    return F.softplus(-scores).mean() if kind == "bce" else (scores - 1).square().mean()


@dataclass
class Trajectory:
    """One instruction-trajectory pair of house A for L_ins (eq. 6)."""

    panos: torch.Tensor
    """[T,3,H,W] panoramas of the path's viewpoints, in [0,1]."""
    view_index: torch.Tensor
    """[T] long: the view towards the next step, as the speaker was trained on."""
    angle_feats: torch.Tensor
    """[T,4] sin h, cos h, sin e, cos e of those views."""
    tokens: torch.Tensor
    """[L] long: the instruction, as the speaker's tokenizer encodes it."""
    texture_source: torch.Tensor
    """[1,3,H,W] one panorama of house B whose texture dresses the whole path."""


def pano_to_views(panos: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The world stage's differentiable cutter: [B,3,H,W] -> [B,36,3,h,w]."""
    from stages.world.views import pano_to_views as cut

    return cut(panos, size=size)


@dataclass
class Frozen:
    """The frozen knowledge models the regularisers consult; None switches their term off."""

    clip: object | None = None
    speaker: object | None = None

    def pano_views(self, panos: torch.Tensor, index: tuple[int, ...]) -> torch.Tensor:
        views = pano_to_views(panos, size=tuple(self.clip.image_size))
        return views[:, torch.as_tensor(index, device=panos.device)]


# eq. 1
def reconstruction_loss(images: torch.Tensor, recon: torch.Tensor) -> torch.Tensor:
    return (images - recon).abs().mean()


# eq. 2, the generator's side: -log(1 - D(G(E(I))))
def adversarial_loss(logits_fake: torch.Tensor, kind: str = "bce") -> torch.Tensor:
    return generated_loss(logits_fake, kind)


# eq. 3, the generator's side: -log(1 - D(I_C)) - log(1 - D(I_D))
def decomposition_loss(logits_c: torch.Tensor, logits_d: torch.Tensor, kind: str = "bce") -> torch.Tensor:
    return generated_loss(logits_c, kind) + generated_loss(logits_d, kind)


# eqs. 2 and 3, D's side (plus the real-image term, see the module docstring)
def discriminator_loss(logits_real: torch.Tensor, logits_rec: torch.Tensor,
                       logits_c: torch.Tensor, logits_d: torch.Tensor, kind: str = "bce") -> dict[str, torch.Tensor]:
    adv = real_loss(logits_rec, kind)
    dec = real_loss(logits_c, kind) + real_loss(logits_d, kind)
    real = generated_loss(logits_real, kind)
    return {"d_adv": adv, "d_dec": dec, "d_real": real, "d_total": adv + dec + 2 * real}


# eq. 4
def texture_loss(model: Dreamer, f_tex_b: torch.Tensor, f_tex_c: torch.Tensor) -> torch.Tensor:
    # One call to M, so that B's and C's vectors are normalised with the same batch statistics.
    both = model.M(torch.cat([f_tex_b, f_tex_c]).float())
    fb, fc = both.chunk(2)
    return (1 - F.cosine_similarity(fb, fc, dim=1)).mean()


# eq. 5
def semantic_loss(frozen: Frozen, pano_a: torch.Tensor, pano_c: torch.Tensor,
                  views: tuple[int, ...]) -> torch.Tensor:
    b, v = pano_a.shape[0], len(views)
    both = frozen.pano_views(torch.cat([pano_a, pano_c]).float(), views).flatten(0, 1)
    feats = frozen.clip.encode_image(both).view(2, b * v, -1)
    return (feats[0] - feats[1]).abs().mean()


# eq. 6
def instruction_loss(model: Dreamer, frozen: Frozen, trajectories: list[Trajectory]) -> torch.Tensor:
    """Mean over trajectories of the frozen speaker's teacher-forced cross-entropy of A's
    instruction, given the views of the path re-dressed with one texture code of house B."""
    steps = [len(tr.view_index) for tr in trajectories]
    f_tex_b = model.E.texture(torch.cat([tr.texture_source for tr in trajectories]))
    _, f_sem_a = model.E(torch.cat([tr.panos for tr in trajectories]))
    owner = torch.repeat_interleave(torch.arange(len(steps), device=f_sem_a.device),
                                    torch.tensor(steps, device=f_sem_a.device))
    pano_c = model.G(f_tex_b[owner], f_sem_a)
    view_index = torch.cat([tr.view_index for tr in trajectories]).to(pano_c.device)
    # The speaker attends over the whole panorama at each step: all 36 views are encoded.
    views = frozen.pano_views(pano_c.float(), tuple(range(36)))
    feats = frozen.clip.encode_image(views.flatten(0, 1)).view(len(view_index), 36, -1)
    t_max, l_max = max(steps), max(len(tr.tokens) for tr in trajectories)
    pano_feats = feats.new_zeros(len(steps), t_max, 36, feats.shape[-1])
    view_ix = torch.zeros(len(steps), t_max, dtype=torch.long, device=feats.device)
    angle_feats = feats.new_zeros(len(steps), t_max, 4)
    tokens = torch.full((len(steps), l_max), PAD_ID, dtype=torch.long, device=feats.device)
    start = 0
    for i, tr in enumerate(trajectories):
        pano_feats[i, : steps[i]] = feats[start : start + steps[i]]
        view_ix[i, : steps[i]] = view_index[start : start + steps[i]]
        angle_feats[i, : steps[i]] = tr.angle_feats.to(feats)
        tokens[i, : len(tr.tokens)] = tr.tokens
        start += steps[i]
    lengths = torch.tensor([len(tr.tokens) for tr in trajectories], device=feats.device)
    feat_lengths = torch.tensor(steps, device=feats.device)
    return frozen.speaker.nll(pano_feats, view_ix, angle_feats, tokens, lengths, feat_lengths).mean()


# eq. 7
def reweighting(l_adv: torch.Tensor, l_dec: torch.Tensor) -> torch.Tensor:
    """alpha = 1 - (L_adv + L_dec) / 2 in [0, 1], a constant to the optimiser."""
    return (1 - (l_adv.detach() + l_dec.detach()) / 2).clamp(0.0, 1.0)


# eq. 8
def total_loss(terms: dict[str, torch.Tensor], s: LossSettings) -> dict[str, torch.Tensor]:
    zero = terms["rec"].new_zeros(())
    reg = sum((terms[k] for k, on in (("tex", s.use_tex), ("sec", s.use_sec), ("ins", s.use_ins)) if on), zero)
    alpha = reweighting(terms["adv"], terms["dec"]) if s.reweight else zero + 1
    out = dict(terms)
    out["alpha"] = alpha
    out["reg"] = alpha * reg
    out["total"] = (s.lambda_rec * terms["rec"] + s.lambda_adv * terms["adv"]
                    + s.lambda_dec * terms["dec"] + s.lambda_reg * out["reg"])
    return out


@dataclass
class GeneratorStep:
    losses: dict[str, torch.Tensor]
    images: dict[str, torch.Tensor] = field(default_factory=dict)
    """I_A, I_B, I_C, I_D and the reconstructions, detached, for D's step and the grids."""


def generator_step(model: Dreamer, pano_a: torch.Tensor, pano_b: torch.Tensor, s: LossSettings,
                   frozen: Frozen, trajectories: list[Trajectory] = ()) -> GeneratorStep:
    """Every generator-side term of eq. 8 for a batch of pairs (I_A[i], I_B[i]) of different houses."""
    b = pano_a.shape[0]
    f_tex, f_sem = model.E(torch.cat([pano_a, pano_b]))
    f_tex_a, f_tex_b = f_tex.chunk(2)
    f_sem_a, f_sem_b = f_sem.chunk(2)
    # One decoder call for the reconstructions and both swaps.
    out = model.G(torch.cat([f_tex, f_tex_b, f_tex_a]), torch.cat([f_sem, f_sem_a, f_sem_b]))
    recon, pano_c, pano_d = out[: 2 * b], out[2 * b : 3 * b], out[3 * b :]
    logits = model.D(out)
    # With a class-aware dreamer the inputs carry class maps as a fourth channel; D, CLIP and the
    # reconstruction see RGB only, and a swap is re-encoded with the class map it was dreamt on.
    pano_a, pano_b, classes_a = pano_a[:, :3], pano_b[:, :3], pano_a
    real = torch.cat([pano_a, pano_b])
    terms = {
        "rec": reconstruction_loss(real.float(), recon.float()),
        "adv": adversarial_loss(logits[: 2 * b], s.gan_loss),
        "dec": decomposition_loss(logits[2 * b : 3 * b], logits[3 * b :], s.gan_loss),
    }
    zero = terms["rec"].new_zeros(())
    terms["tex"] = texture_loss(model, f_tex_b.detach(), model.E.texture(with_classes(pano_c, classes_a))) if s.use_tex else zero
    terms["sec"] = (semantic_loss(frozen, pano_a, pano_c, s.sec_views)
                    if s.use_sec and frozen.clip is not None else zero)
    terms["ins"] = (instruction_loss(model, frozen, list(trajectories))
                    if s.use_ins and frozen.speaker is not None and trajectories else zero)
    images = {"A": pano_a, "B": pano_b, "C": pano_c.detach(), "D": pano_d.detach(), "rec": recon.detach()}
    return GeneratorStep(total_loss(terms, s), images)


def discriminator_step(model: Dreamer, step: GeneratorStep, s: LossSettings) -> dict[str, torch.Tensor]:
    im = step.images
    b = im["A"].shape[0]
    logits = model.D(torch.cat([im["A"], im["B"], im["rec"], im["C"], im["D"]]))
    return discriminator_loss(logits[: 2 * b], logits[2 * b : 4 * b], logits[4 * b : 5 * b], logits[5 * b :], s.gan_loss)
