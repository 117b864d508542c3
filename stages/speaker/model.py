"""The speaker (Fried et al. 2018, in the EnvDrop form of Tan et al. 2019).

At each step of a trajectory the speaker sees the whole panorama: the frozen CLIP features of
all 36 views, each with (sin, cos) of its heading and elevation relative to the agent, and
which of them the agent walks along. As in EnvDrop's speaker, an LSTM reads the chosen views,
its output at each step attends over that step's 36 views, and a second LSTM reads the
attended panoramas: the encoded steps. An LSTM decoder reads the words; each of its outputs
attends over the encoded steps and is projected to the vocabulary. The attention does not feed
back into the decoder's input, so teacher forcing runs the whole instruction in one LSTM call:
training and the dreamer's instruction-consistency loss (``nll``) are a few matrix products.

Decoding (``generate``): greedy, sampled (temperature, nucleus ``top_p``) or beam (length
penalty ``length_penalty``), each with optional n-gram blocking (``no_repeat_ngram``): a word
that would repeat an n-gram the instruction already holds is not written, which removes the
"turn left and turn left and turn left" loops of a small speaker.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from schemas.views import N_VIEWS, angle_feature_torch, view_elevation_torch, view_heading_torch
from stages.lib.layers import Dropout
from stages.lib.text import BOS_ID, EOS_ID, PAD_ID, UNK_ID, Tokenizer

ANGLE_DIM = 4


def pano_angle_features(view_ix: torch.Tensor, angle_feats: torch.Tensor) -> torch.Tensor:
    """[B,T,36,4] (sin h, cos h, sin e, cos e) of every view relative to the agent's heading.

    The agent's heading on arriving at a step is the chosen view's world heading minus its
    relative heading (``angle_feats``); view ``k`` looks at world heading ``(k % 12) * 30°`` and
    elevation ``(k // 12 - 1) * 30°`` (DESIGN.md).
    """
    k = torch.arange(N_VIEWS, device=angle_feats.device)
    world_h = view_heading_torch(k, angle_feats.dtype)
    elev = view_elevation_torch(k, angle_feats.dtype)
    arrive = view_heading_torch(view_ix, angle_feats.dtype) - torch.atan2(angle_feats[..., 0], angle_feats[..., 1])
    rel = world_h[None, None, :] - arrive[..., None]
    return angle_feature_torch(rel, elev)


@dataclass
class SpeakerModelConfig:
    feat_dim: int = 128
    """Size of the view features (the CLIP embedding size)."""
    vocab_size: int = 1000
    word_dim: int = 128
    hidden: int = 256
    dropout: float = 0.3
    max_len: int = 60
    """Longest instruction the decoder writes, in tokens including bos and eos."""


def _step_mask(lengths: torch.Tensor | None, steps: int, batch: int, device) -> torch.Tensor:
    """[B,T] True where a trajectory step is real (not padding)."""
    if lengths is None:
        return torch.ones(batch, steps, dtype=torch.bool, device=device)
    return torch.arange(steps, device=device)[None, :] < lengths.to(device)[:, None]


def _lstm(x: torch.Tensor, mask: torch.Tensor, lstm: nn.LSTM):
    lengths = mask.sum(1).cpu()
    packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
    out, state = lstm(packed)
    out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=x.shape[1])
    return out, state


class TrajectoryEncoder(nn.Module):
    """EnvDrop's speaker encoder: chosen views -> LSTM -> attention over the 36 views -> LSTM."""

    def __init__(self, cfg: SpeakerModelConfig):
        super().__init__()
        width = cfg.feat_dim + ANGLE_DIM
        self.proj = nn.Linear(width, cfg.hidden)
        self.lstm = nn.LSTM(cfg.hidden, cfg.hidden, batch_first=True)
        self.view_query = nn.Linear(cfg.hidden, width, bias=False)
        self.view_out = nn.Linear(cfg.hidden + width, cfg.hidden, bias=False)
        self.post = nn.LSTM(cfg.hidden, cfg.hidden, batch_first=True)
        self.drop = Dropout(cfg.dropout)

    def forward(self, pano, chosen, mask):
        """``pano`` [B,T,36,F] and ``chosen`` [B,T,F] (features with their angles) -> ([B,T,H], state)."""
        x = self.drop(torch.tanh(self.proj(self.drop(chosen))))
        h, _ = _lstm(x, mask, self.lstm)
        pano = self.drop(pano)
        scores = torch.einsum("btf,btvf->btv", self.view_query(h), pano)
        seen = torch.einsum("btv,btvf->btf", scores.softmax(-1), pano)
        x = self.drop(torch.tanh(self.view_out(torch.cat([h, seen], -1))))
        ctx, state = _lstm(x, mask, self.post)
        # The first LSTM's steps are added back: what the agent does at each step (its turn, the
        # view it walks along) reaches the decoder directly, not only through the panorama LSTM.
        return self.drop(ctx + h), state


class Attention(nn.Module):
    """Luong's "general" attention: score = h W ctx, output tanh(W [h; weighted ctx])."""

    def __init__(self, hidden: int):
        super().__init__()
        self.query = nn.Linear(hidden, hidden, bias=False)
        self.out = nn.Linear(2 * hidden, hidden, bias=False)

    def forward(self, h: torch.Tensor, ctx: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        # h [B,L,H], ctx [B,T,H], mask [B,T]
        scores = torch.einsum("blh,bth->blt", self.query(h), ctx)
        scores = scores.masked_fill(~mask[:, None, :], float("-inf"))
        weighted = torch.einsum("blt,bth->blh", scores.softmax(-1), ctx)
        return torch.tanh(self.out(torch.cat([h, weighted], -1)))


class InstructionDecoder(nn.Module):
    def __init__(self, cfg: SpeakerModelConfig):
        super().__init__()
        self.embed = nn.Embedding(cfg.vocab_size, cfg.word_dim, padding_idx=PAD_ID)
        self.lstm = nn.LSTM(cfg.word_dim, cfg.hidden, batch_first=True)
        self.attn = Attention(cfg.hidden)
        self.drop = Dropout(cfg.dropout)
        self.head = nn.Linear(cfg.hidden, cfg.vocab_size)

    def forward(self, words, state, ctx, mask):
        """Logits [B,L,V] for the next word after each of ``words`` [B,L], and the new state."""
        x, state = self.lstm(self.drop(self.embed(words)), state)
        return self.head(self.drop(self.attn(self.drop(x), ctx, mask))), state


class DecoderStep:
    """One decoding step of ``InstructionDecoder`` for inference, with the algebra rearranged.

    The word-embedding input transform and the attention's key and value projections do not
    depend on the step, so they are computed once (per vocabulary, per trajectory) instead of
    once per word: about a third fewer multiply-adds per word than ``InstructionDecoder``.
    """

    def __init__(self, dec: InstructionDecoder, ctx: torch.Tensor):
        lstm, hid = dec.lstm, dec.lstm.hidden_size
        self.word_gates = dec.embed.weight @ lstm.weight_ih_l0.T + lstm.bias_ih_l0 + lstm.bias_hh_l0
        self.w_hh = lstm.weight_hh_l0.T
        self.keys = ctx @ dec.attn.query.weight
        w = dec.attn.out.weight
        self.w_h = w[:, :hid].T
        self.values = ctx @ w[:, hid:].T
        self.head = dec.head

    def select(self, keep: torch.Tensor) -> None:
        self.keys, self.values = self.keys[keep], self.values[keep]

    def __call__(self, words, h, c, mask):
        """Logits [B,V] after ``words`` [B], from state ``h``, ``c`` [B,H]."""
        i, f, g, o = (self.word_gates[words] + h @ self.w_hh).chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        scores = torch.einsum("bh,bth->bt", h, self.keys).masked_fill(~mask, float("-inf"))
        att = torch.einsum("bt,bth->bh", scores.softmax(-1), self.values)
        return self.head(torch.tanh(h @ self.w_h + att)), h, c


class Speaker(nn.Module):
    def __init__(self, cfg: SpeakerModelConfig, tokenizer: Tokenizer):
        super().__init__()
        if len(tokenizer) != cfg.vocab_size:
            raise ValueError(f"tokenizer has {len(tokenizer)} words, config says {cfg.vocab_size}")
        self.cfg = cfg
        self.tokenizer = tokenizer
        self.encoder = TrajectoryEncoder(cfg)
        self.decoder = InstructionDecoder(cfg)

    @property
    def device(self) -> torch.device:
        return self.decoder.head.weight.device

    def encode(self, pano_feats, view_ix, angle_feats, feat_lengths=None):
        """Encoded steps [B,T,H], the decoder's start state and the step mask [B,T].

        ``pano_feats`` [B,T,36,D] are the CLIP features of every view at each step, ``view_ix``
        [B,T] the view walked along, ``angle_feats`` [B,T,4] its angles relative to the agent.
        """
        batch, steps = view_ix.shape
        mask = _step_mask(feat_lengths, steps, batch, pano_feats.device)
        pano = torch.cat([pano_feats, pano_angle_features(view_ix, angle_feats).to(pano_feats)], -1)
        chosen_feats = pano_feats.gather(2, view_ix[..., None, None].expand(-1, -1, 1, pano_feats.shape[-1])).squeeze(2)
        ctx, state = self.encoder(pano, torch.cat([chosen_feats, angle_feats.to(pano_feats)], -1), mask)
        return ctx, state, mask

    def nll(self, pano_feats: torch.Tensor, view_ix: torch.Tensor, angle_feats: torch.Tensor, tokens: torch.Tensor,
            lengths, feat_lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Teacher-forced mean cross-entropy per instruction [B], differentiable w.r.t. the features.

        ``tokens`` [B,L] are ``tokenizer.encode`` outputs (bos ... eos) right-padded; ``lengths``
        their unpadded lengths. ``feat_lengths`` [B] gives the real number of trajectory steps
        when trajectories of different lengths are padded into one batch (default: all T).
        """
        lengths = torch.as_tensor(lengths, device=tokens.device)
        ctx, state, mask = self.encode(pano_feats, view_ix, angle_feats, feat_lengths)
        logits, _ = self.decoder(tokens[:, :-1], state, ctx, mask)
        target = tokens[:, 1:]
        ce = F.cross_entropy(logits.transpose(1, 2), target, reduction="none")
        valid = torch.arange(target.shape[1], device=tokens.device)[None, :] < (lengths[:, None] - 1)
        return (ce * valid).sum(1) / valid.sum(1).clamp(min=1)

    @torch.no_grad()
    def generate(self, pano_feats, view_ix, angle_feats, feat_lengths=None, method: str = "greedy",
                 temperature: float = 1.0, top_p: float = 1.0, beam: int = 4, length_penalty: float = 1.0,
                 no_repeat_ngram: int = 0, generator: torch.Generator | None = None,
                 max_len: int | None = None) -> list[list[int]]:
        """Word ids (without bos/eos) of one instruction per trajectory.

        ``method`` is "greedy", "sample" (softmax with ``temperature``, restricted to the
        smallest set of words holding ``top_p`` of the probability, drawn with ``generator``) or
        "beam" (width ``beam``; the best finished beam by log-probability / length **
        ``length_penalty``: 1 is the mean per word, 0 the plain sum). ``no_repeat_ngram`` n >= 2
        forbids any n-gram to occur twice in an instruction (0: off).
        """
        if no_repeat_ngram == 1 or no_repeat_ngram < 0:
            raise ValueError("no_repeat_ngram is 0 (off) or an n-gram length of at least 2")
        max_len = max_len or self.cfg.max_len
        ctx, state, mask = self.encode(pano_feats, view_ix, angle_feats, feat_lengths)
        if method == "beam":
            return self._beam(ctx, state, mask, beam, max_len, length_penalty, no_repeat_ngram)
        if method not in ("greedy", "sample"):
            raise ValueError(f"unknown decoding method {method!r}: greedy, sample or beam")
        batch = ctx.shape[0]
        out = torch.full((batch, max_len), PAD_ID, dtype=torch.long, device=ctx.device)
        alive = torch.arange(batch, device=ctx.device)
        words = torch.full((batch,), BOS_ID, dtype=torch.long, device=ctx.device)
        step = DecoderStep(self.decoder, ctx)
        h, c = state[0][0], state[1][0]
        for t in range(max_len - 1):
            logits, h, c = step(words, h, c, mask)
            logits = _ban_specials(logits, t == 0)
            if no_repeat_ngram:
                _block_repeats(logits, out[alive, :t], no_repeat_ngram)
            if method == "greedy":
                words = logits.argmax(-1)
            else:
                words = _sample(logits / temperature, generator, top_p)
            out[alive, t] = words
            # Finished instructions leave the batch, so later steps cost only what is left.
            going = words != EOS_ID
            if not going.all():
                alive, words, h, c, mask = alive[going], words[going], h[going], c[going], mask[going]
                step.select(going)
            if len(alive) == 0:
                break
        return [_strip(row) for row in out.tolist()]

    def _beam(self, ctx, state, mask, k: int, max_len: int, length_penalty: float, no_repeat: int) -> list[list[int]]:
        batch, dev = ctx.shape[0], ctx.device
        vocab = self.cfg.vocab_size
        ctx, mask = ctx.repeat_interleave(k, 0), mask.repeat_interleave(k, 0)
        h, c = state[0].repeat_interleave(k, 1), state[1].repeat_interleave(k, 1)
        score = torch.full((batch, k), float("-inf"), device=dev)
        score[:, 0] = 0.0  # the k beams start equal: keep one so that step one is not k copies
        seqs = torch.full((batch * k, 0), PAD_ID, dtype=torch.long, device=dev)
        done = torch.zeros(batch * k, dtype=torch.bool, device=dev)
        length = torch.zeros(batch * k, device=dev)
        words = torch.full((batch * k, 1), BOS_ID, dtype=torch.long, device=dev)
        for t in range(max_len - 1):
            logits, (h, c) = self.decoder(words, (h, c), ctx, mask)
            logits = _ban_specials(logits[:, -1], t == 0)
            if no_repeat:
                _block_repeats(logits, seqs, no_repeat)
            logp = logits.log_softmax(-1)
            # A finished beam may only "write" pad, at no cost, so that it keeps its score.
            logp[done] = float("-inf")
            logp[done, PAD_ID] = 0.0
            total = (score.view(-1, 1) + logp).view(batch, k * vocab)
            score, flat = total.topk(k, dim=1)
            src = (flat // vocab + torch.arange(batch, device=dev)[:, None] * k).view(-1)
            nxt = (flat % vocab).view(-1)
            seqs = torch.cat([seqs[src], nxt[:, None]], 1)
            h, c = h[:, src], c[:, src]
            was_done = done[src]
            length = length[src] + (~was_done).float()
            done = was_done | (nxt == EOS_ID)
            if done.all():
                break
            words = nxt[:, None]
        best = (score / length.view(batch, k).clamp(min=1) ** length_penalty).argmax(1) + torch.arange(batch, device=dev) * k
        return [_strip(row) for row in seqs[best].tolist()]

    def decode_texts(self, ids: list[list[int]]) -> list[str]:
        return [self.tokenizer.decode(row) for row in ids]


def _block_repeats(logits: torch.Tensor, history: torch.Tensor, n: int) -> None:
    """Forbid, in place, each row's words that would repeat an n-gram of its ``history`` [B,t].

    The last n-1 words written are compared with every earlier window of n-1 words; the word
    that followed a matching window is banned. All rows at once: O(B * t * n) per step.
    """
    t = history.shape[1]
    if t < n - 1 or t == 0:
        return
    prefix = history[:, t - n + 1 :]  # [B, n-1]
    windows = history.unfold(1, n - 1, 1)[:, : t - n + 1]  # windows that a word followed
    if windows.shape[1] == 0:
        return
    followers = history[:, n - 1 :]  # [B, t-n+1]
    match = (windows == prefix[:, None, :]).all(-1)
    rows, cols = match.nonzero(as_tuple=True)
    logits[rows, followers[rows, cols]] = float("-inf")


NUCLEUS_K = 64
"""Nucleus sampling sorts only the top this many words of a row when they hold ``top_p``."""


def _sample(logits: torch.Tensor, generator: torch.Generator | None, top_p: float = 1.0) -> torch.Tensor:
    """One draw per row from softmax(logits), by inverting the CDF; nucleus when ``top_p`` < 1.

    Same distribution as ``torch.multinomial`` at a fraction of its cost on CPU, since it
    needs one uniform number per row instead of one per word. With ``top_p`` the words are
    sorted by probability and only the smallest prefix holding ``top_p`` of it is kept
    (Holtzman et al. 2020): the long tail of odd words is never drawn. The prefix is found
    among the top ``NUCLEUS_K`` words (``topk``), and the whole row is sorted only where they
    hold less: a third of captioning's time went to sorting whole vocabularies.
    """
    probs = logits.softmax(-1)
    u = torch.rand(len(probs), 1, generator=generator, device=probs.device)
    if top_p >= 1.0:
        return _invert_cdf(probs, u)
    top, order = probs.topk(min(NUCLEUS_K, probs.shape[-1]), dim=-1)
    wide = top.sum(-1) < top_p
    pick = _nucleus(top, order, u, top_p)
    if wide.any():
        pick[wide] = _nucleus(*probs[wide].sort(-1, descending=True), u[wide], top_p)
    return pick


def _nucleus(ranked: torch.Tensor, order: torch.Tensor, u: torch.Tensor, top_p: float) -> torch.Tensor:
    """Draws ``u`` [B,1] in [0, 1) from the smallest prefix of ``ranked`` (probabilities sorted
    descending, word ids ``order``) that holds ``top_p``."""
    before = ranked.cumsum(-1) - ranked
    return order.gather(1, _invert_cdf(ranked.masked_fill(before >= top_p, 0.0), u)[:, None]).squeeze(1)


def _invert_cdf(probs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Per row, the index where ``u`` (a fraction of the row's total) falls in its cumulative sum."""
    cdf = probs.cumsum(-1)
    return torch.searchsorted(cdf, u * cdf[:, -1:]).clamp(max=cdf.shape[1] - 1).squeeze(1)


def _ban_specials(logits: torch.Tensor, first: bool) -> torch.Tensor:
    """Logits with pad, bos and unk made impossible (and eos at the first word, so that no
    instruction is empty): a written instruction never holds them."""
    logits = logits.clone()
    logits[:, [PAD_ID, BOS_ID, UNK_ID] + ([EOS_ID] if first else [])] = float("-inf")
    return logits


def _strip(row: list[int]) -> list[int]:
    out = []
    for i in row:
        if i in (EOS_ID, PAD_ID):
            break
        out.append(i)
    return out


def checkpoint_dict(model: Speaker, step: int, extra: dict | None = None) -> dict:
    """What ``speaker.pt`` holds: plain types only, so it loads with ``weights_only=True``."""
    return {"config": asdict(model.cfg), "model": model.state_dict(),
            "vocab": list(model.tokenizer.words), "step": step, **(extra or {})}


def model_from_checkpoint(ckpt: dict) -> Speaker:
    model = Speaker(SpeakerModelConfig(**ckpt["config"]), Tokenizer(ckpt["vocab"]))
    model.load_state_dict(ckpt["model"])
    return model


def load_speaker(path: Path, device="cpu") -> Speaker:
    """The frozen speaker of ``checkpoints/speaker.pt``: eval mode, no parameter needs a gradient."""
    ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    model = model_from_checkpoint(ckpt).to(device).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model
