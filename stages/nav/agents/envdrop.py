"""The EnvDrop follower (Tan et al. 2019; KED's "RCM*" backbone), sized for a 2-core CPU.

As ``r2r_src/model.py``: ``EncoderLSTM`` (a bidirectional LSTM over the words; the decoder
starts from tanh(W max-pool ctx)), ``AttnDecoderLSTM`` (the previous action's angle embedded,
the panorama attended by the last hidden state, an LSTM cell, attention over the words giving
h~, candidate logits from ``SoftDotAttention`` of h~ over the candidates) and a ``Critic``. Each
view / candidate feature is the CLIP-like embedding with the angle feature appended; STOP is a
zero feature plus a learned embedding. docs/validation.md 3.1 gives the sizes (paper -> small).

Its key idea is environmental dropout (``envdrop``): ``environment`` drops the same feature
channels for a whole batch, ``feature`` drops channels per episode, ``none`` switches it off.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from stages.lib.text import PAD_ID
from stages.nav.agents.common import DropMode, Policy, SoftDotAttention, masked
from stages.nav.env import Observation


@dataclass(frozen=True)
class EnvDropConfig:
    word_dim: int = 128
    enc_hidden: int = 128          # per direction: ctx is 2 x 128
    hidden: int = 256
    action_dim: int = 64
    dropout: float = 0.5
    envdrop: DropMode = "environment"
    feature_dropout: float = 0.3
    lr: float = 5e-4               # RMSprop; EnvDrop's 1e-4 is for 80K-iteration runs
    optimizer: str = "rmsprop"
    il_weight: float = 0.2         # EnvDrop's mlWeight with A2C on sampled actions
    recipe: str = "il+a2c"       # stages.nav.train


_UNI_NAMES = ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0")


class InstructionEncoder(nn.Module):
    """EnvDrop's ``EncoderLSTM``: word embeddings, a bidirectional LSTM, and the decoder's first
    state, tanh(W max-pool ctx). KIM-Net reads its anonymised words with it."""

    def __init__(self, vocab_size: int, word_dim: int, enc_hidden: int, hidden: int):
        super().__init__()
        self.embed = nn.Embedding(vocab_size, word_dim, padding_idx=PAD_ID)
        self.lstm = nn.LSTM(word_dim, enc_hidden, batch_first=True, bidirectional=True)
        self.init_h = nn.Linear(2 * enc_hidden, hidden)
        self.init_c = nn.Linear(2 * enc_hidden, hidden)
        # A one-direction LSTM of the same sizes that ``_bidirectional`` runs with either
        # direction's weights of self.lstm: on the meta device and not registered, so it holds no
        # weights, draws no random numbers and is not in the state_dict.
        self.__dict__["_uni"] = nn.LSTM(word_dim, enc_hidden, batch_first=True, device="meta")

    def forward(self, tokens: torch.Tensor, lengths: torch.Tensor, drop: nn.Module):
        """(ctx (A, L, 2 enc_hidden), ctx_mask (A, L), h, c) of PAD-padded ``tokens``; ``drop`` is
        the policy's dropout on the word embeddings (the caller drops ctx where it keeps it)."""
        words = drop(self.embed(tokens))
        ctx_mask = tokens != PAD_ID
        ctx = self._bidirectional(words, ctx_mask, lengths.to(tokens.device))
        pooled = ctx.masked_fill(~ctx_mask[..., None], float("-inf")).max(dim=1).values
        return ctx, ctx_mask, torch.tanh(self.init_h(pooled)), torch.tanh(self.init_c(pooled))

    def _bidirectional(self, words: torch.Tensor, valid: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """The bidirectional LSTM over each row's first ``lengths`` words, 0 past them: what a
        packed sequence gives, but as two padded passes (the reverse one over each row's words
        flipped in place), since on a CPU the packed LSTM's backward zero-fills its whole input
        once per time step (a third of the encoder's time, ``bench/bench_agents.py``). The
        parameters stay ``self.lstm``'s, so checkpoints are unchanged."""
        L = words.shape[1]
        t = torch.arange(L, device=words.device)
        flip = torch.where(valid, lengths[:, None] - 1 - t[None], t[None])[..., None]  # (A, L, 1)
        out = []
        words = words.float()
        for suffix, x in (("", words), ("_reverse", words.gather(1, flip.expand_as(words)))):
            weights = {name: getattr(self.lstm, name + suffix) for name in _UNI_NAMES}
            # fp32 under a bf16 autocast (stages.lib.precision): oneDNN has no bf16 LSTM on
            # CPUs without bf16 instructions, and a bf16 state would drift over 80 words.
            with torch.autocast(x.device.type, enabled=False):
                y, _ = torch.func.functional_call(self._uni, weights, (x,))
            out.append(y if not suffix else y.gather(1, flip.expand_as(y)))
        return torch.cat(out, dim=2) * valid[..., None]


class PanoramicDecoder(nn.Module):
    """EnvDrop's ``AttnDecoderLSTM`` step up to h~: the panorama attended by the last hidden state,
    an LSTM cell on (the previous action's embedded angle, that view), attention over the words.
    KIM-Net's follower is this step, its candidate query gated by the matchers."""

    def __init__(self, view_dim: int, angle_dim: int, action_dim: int, hidden: int, ctx_dim: int):
        super().__init__()
        self.action_embed = nn.Sequential(nn.Linear(angle_dim, action_dim), nn.Tanh())
        self.feat_att_layer = SoftDotAttention(hidden, view_dim, output=False)
        self.lstm = nn.LSTMCell(action_dim + view_dim, hidden)
        self.attention_layer = SoftDotAttention(hidden, ctx_dim)

    def forward(self, state: dict, pano: torch.Tensor, drop: nn.Module):
        """(h, c, h~, the attended view) from ``state``'s h, c, prev, ctx and ctx_mask."""
        attended = self.feat_att_layer(drop(state["h"]), pano)
        x = torch.cat([self.action_embed(state["prev"]), attended], dim=1)
        h, c = self.lstm(drop(x), (state["h"], state["c"]))
        h_tilde, _ = self.attention_layer(drop(h), state["ctx"], state["ctx_mask"])
        return h, c, h_tilde, attended


class EnvDropPolicy(Policy):
    def __init__(self, cfg: EnvDropConfig, vocab_size: int, feat_dim: int, angle_dim: int):
        super().__init__()
        self.cfg = cfg
        d = feat_dim + angle_dim
        # Built in EnvDrop's order (encoder, dropout, decoder), which fixes the initial weights.
        self.encoder = InstructionEncoder(vocab_size, cfg.word_dim, cfg.enc_hidden, cfg.hidden)
        self.drop = nn.Dropout(cfg.dropout)
        self.decoder = PanoramicDecoder(d, angle_dim, cfg.action_dim, cfg.hidden, 2 * cfg.enc_hidden)
        self.candidate_att_layer = SoftDotAttention(cfg.hidden, d, output=False)
        self.stop_embedding = nn.Parameter(torch.zeros(d))
        self.critic = nn.Sequential(nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
                                    nn.Linear(cfg.hidden, 1))

    def start(self, obs: Observation, info, sup=None):
        tokens = obs.instr
        ctx, ctx_mask, h, c = self.encoder(tokens, obs.instr_len, self.drop)
        prev = torch.zeros(len(tokens), obs.cand.angles.shape[-1], device=tokens.device)
        return {"h": h, "c": c, "ctx": self.drop(ctx), "ctx_mask": ctx_mask, "prev": prev}

    def act(self, state, obs: Observation, mask, sup=None):
        pano = torch.cat([masked(obs.view_feats, mask, obs.rows), obs.view_angles], dim=2)
        cand = torch.cat([masked(obs.cand.feats, mask, obs.rows), obs.cand.angles], dim=2)
        cand = torch.cat([cand[:, :1] + self.stop_embedding, cand[:, 1:]], dim=1)
        h, c, h_tilde, _ = self.decoder(state, pano, self.drop)
        logits = self.candidate_att_layer.scores(self.drop(h_tilde), cand)
        value = self.critic(h_tilde).squeeze(1)
        return logits, value, {**state, "h": h, "c": c, "cand_angles": obs.cand.angles}
