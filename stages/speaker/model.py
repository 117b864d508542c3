"""The speaker (Fried et al. 2018, in the EnvDrop form of Tan et al. 2019).

An LSTM encodes the trajectory, one step per viewpoint: the frozen CLIP feature of the view
towards the next viewpoint and (sin, cos) of its heading and elevation relative to the agent.
An LSTM decoder reads the words; each of its outputs attends over the encoded steps and is
projected to the vocabulary. The attention does not feed back into the decoder's input, so
teacher forcing runs the whole instruction in one LSTM call: training and the dreamer's
instruction-consistency loss (``nll``) are a few matrix products per batch.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from stages.text import BOS_ID, EOS_ID, PAD_ID, UNK_ID, Tokenizer

ANGLE_DIM = 4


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


class TrajectoryEncoder(nn.Module):
    def __init__(self, cfg: SpeakerModelConfig):
        super().__init__()
        self.proj = nn.Linear(cfg.feat_dim + ANGLE_DIM, cfg.hidden)
        self.lstm = nn.LSTM(cfg.hidden, cfg.hidden, batch_first=True)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, view_feats, angle_feats, mask):
        x = self.drop(torch.tanh(self.proj(torch.cat([view_feats, angle_feats], -1))))
        lengths = mask.sum(1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        out, (h, c) = self.lstm(packed)
        ctx, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=x.shape[1])
        return self.drop(ctx), (h, c)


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
        self.drop = nn.Dropout(cfg.dropout)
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

    def encode(self, view_feats, angle_feats, feat_lengths=None):
        mask = _step_mask(feat_lengths, view_feats.shape[1], view_feats.shape[0], view_feats.device)
        ctx, state = self.encoder(view_feats, angle_feats, mask)
        return ctx, state, mask

    def nll(self, view_feats: torch.Tensor, angle_feats: torch.Tensor, tokens: torch.Tensor,
            lengths, feat_lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Teacher-forced mean cross-entropy per instruction [B], differentiable w.r.t. the features.

        ``tokens`` [B,L] are ``tokenizer.encode`` outputs (bos ... eos) right-padded; ``lengths``
        their unpadded lengths. ``feat_lengths`` [B] gives the real number of trajectory steps
        when trajectories of different lengths are padded into one batch (default: all T).
        """
        lengths = torch.as_tensor(lengths, device=tokens.device)
        ctx, state, mask = self.encode(view_feats, angle_feats, feat_lengths)
        logits, _ = self.decoder(tokens[:, :-1], state, ctx, mask)
        target = tokens[:, 1:]
        ce = F.cross_entropy(logits.transpose(1, 2), target, reduction="none")
        valid = torch.arange(target.shape[1], device=tokens.device)[None, :] < (lengths[:, None] - 1)
        return (ce * valid).sum(1) / valid.sum(1).clamp(min=1)

    @torch.no_grad()
    def generate(self, view_feats, angle_feats, feat_lengths=None, method: str = "greedy",
                 temperature: float = 1.0, beam: int = 4, generator: torch.Generator | None = None,
                 max_len: int | None = None) -> list[list[int]]:
        """Word ids (without bos/eos) of one instruction per trajectory.

        ``method`` is "greedy", "sample" (softmax with ``temperature``, drawn with ``generator``)
        or "beam" (width ``beam``, highest mean log-probability per word).
        """
        max_len = max_len or self.cfg.max_len
        ctx, state, mask = self.encode(view_feats, angle_feats, feat_lengths)
        if method == "beam":
            return self._beam(ctx, state, mask, beam, max_len)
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
            if method == "greedy":
                words = logits.argmax(-1)
            else:
                words = _sample(logits / temperature, generator)
            out[alive, t] = words
            # Finished instructions leave the batch, so later steps cost only what is left.
            going = words != EOS_ID
            if not going.all():
                alive, words, h, c, mask = alive[going], words[going], h[going], c[going], mask[going]
                step.select(going)
            if len(alive) == 0:
                break
        return [_strip(row) for row in out.tolist()]

    def _beam(self, ctx, state, mask, k: int, max_len: int) -> list[list[int]]:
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
            logp = _ban_specials(logits[:, -1], t == 0).log_softmax(-1)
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
        best = (score / length.view(batch, k)).argmax(1) + torch.arange(batch, device=dev) * k
        return [_strip(row) for row in seqs[best].tolist()]

    def decode_texts(self, ids: list[list[int]]) -> list[str]:
        return [self.tokenizer.decode(row) for row in ids]


def _sample(logits: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """One draw per row from softmax(logits), by inverting the CDF.

    Same distribution as ``torch.multinomial`` at a fraction of its cost on CPU, since it
    needs one uniform number per row instead of one per word.
    """
    cdf = logits.softmax(-1).cumsum(-1)
    u = torch.rand(len(cdf), 1, generator=generator, device=cdf.device) * cdf[:, -1:]
    return torch.searchsorted(cdf, u).squeeze(1).clamp(max=cdf.shape[1] - 1)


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
