"""The EnvDrop follower (Tan et al. 2019; KED's "RCM*" backbone), sized for a 2-core CPU.

As ``r2r_src/model.py``: ``EncoderLSTM`` (a bidirectional LSTM over the words; the decoder
starts from tanh(W max-pool ctx)), ``AttnDecoderLSTM`` (the previous action's angle embedded,
the panorama attended by the last hidden state, an LSTM cell, attention over the words giving
h~, candidate logits from ``SoftDotAttention`` of h~ over the candidates) and a ``Critic``. Each
view / candidate feature is the CLIP-like embedding with the angle feature appended; STOP is a
zero feature plus a learned embedding. VALIDATION.md 3.1 gives the sizes (paper -> small).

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


class EnvDropPolicy(Policy):
    def __init__(self, cfg: EnvDropConfig, vocab_size: int, feat_dim: int, angle_dim: int):
        super().__init__()
        self.cfg = cfg
        d = feat_dim + angle_dim
        self.embed = nn.Embedding(vocab_size, cfg.word_dim, padding_idx=PAD_ID)
        self.encoder = nn.LSTM(cfg.word_dim, cfg.enc_hidden, batch_first=True, bidirectional=True)
        ctx = 2 * cfg.enc_hidden
        self.init_h = nn.Linear(ctx, cfg.hidden)
        self.init_c = nn.Linear(ctx, cfg.hidden)
        self.drop = nn.Dropout(cfg.dropout)
        self.action_embed = nn.Sequential(nn.Linear(angle_dim, cfg.action_dim), nn.Tanh())
        self.feat_att_layer = SoftDotAttention(cfg.hidden, d, output=False)
        self.lstm = nn.LSTMCell(cfg.action_dim + d, cfg.hidden)
        self.attention_layer = SoftDotAttention(cfg.hidden, ctx)
        self.candidate_att_layer = SoftDotAttention(cfg.hidden, d, output=False)
        self.stop_embedding = nn.Parameter(torch.zeros(d))
        self.critic = nn.Sequential(nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
                                    nn.Linear(cfg.hidden, 1))

    def start(self, obs: Observation, env):
        tokens, lengths = obs.instr, obs.instr_len
        words = self.drop(self.embed(tokens))
        packed = nn.utils.rnn.pack_padded_sequence(words, lengths.cpu(), batch_first=True, enforce_sorted=False)
        out, _ = self.encoder(packed)
        ctx, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=tokens.shape[1])
        ctx_mask = tokens != PAD_ID
        pooled = ctx.masked_fill(~ctx_mask[..., None], float("-inf")).max(dim=1).values
        h, c = torch.tanh(self.init_h(pooled)), torch.tanh(self.init_c(pooled))
        prev = torch.zeros(len(tokens), obs.cand_angles.shape[-1], device=tokens.device)
        return {"h": h, "c": c, "ctx": self.drop(ctx), "ctx_mask": ctx_mask, "prev": prev}

    def act(self, state, obs: Observation, mask):
        pano = torch.cat([masked(obs.view_feats, mask, obs.rows), obs.view_angles], dim=2)
        cand = torch.cat([masked(obs.cand_feats, mask, obs.rows), obs.cand_angles], dim=2)
        cand = torch.cat([cand[:, :1] + self.stop_embedding, cand[:, 1:]], dim=1)
        attended = self.feat_att_layer(self.drop(state["h"]), pano)
        x = torch.cat([self.action_embed(state["prev"]), attended], dim=1)
        h, c = self.lstm(self.drop(x), (state["h"], state["c"]))
        h_tilde, _ = self.attention_layer(self.drop(h), state["ctx"], state["ctx_mask"])
        logits = self.candidate_att_layer.scores(self.drop(h_tilde), cand)
        value = self.critic(h_tilde).squeeze(1)
        return logits, value, {**state, "h": h, "c": c, "cand_angles": obs.cand_angles}
