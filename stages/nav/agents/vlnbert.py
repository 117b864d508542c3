"""A recurrent VLN-BERT (Hong et al. CVPR 2021), small and trained from scratch.

As ``vlnbert_PREVALENT.py``: the instruction goes once through ``lalayer`` self-attention layers
(the language branch); at each step a **state token** (the [CLS] output at the first step,
then the state carried over, concatenated with the previous action's angle feature and
projected: ``action_state_project``) and the candidate tokens go through ``addlayer`` layers
(cross-attention to the words, then self-attention over [state; candidates], then the FFN).
The action logits are the last layer's state -> candidate attention scores averaged over the
heads; the new state is ``state_proj([h_state ; LN(attended words * attended candidates)])``.
No PREVALENT / OSCAR pre-training (the largest deviation from the paper: the report says so).

Its key idea is the recurrent state (``recurrent_state``): ``off`` re-initialises the state
from [CLS] every step, so the agent has no memory of where it has been.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from stages.lib.text import PAD_ID
from stages.nav.agents.common import DropMode, Policy, masked
from stages.nav.env import Observation


@dataclass(frozen=True)
class VLNBertConfig:
    d_model: int = 128
    heads: int = 4
    lang_layers: int = 2
    cross_layers: int = 2
    dropout: float = 0.1
    max_words: int = 80
    recurrent_state: bool = True
    envdrop: DropMode = "feature"
    feature_dropout: float = 0.4
    lr: float = 2e-4               # AdamW; 1e-5 in the paper is for a pre-trained model
    optimizer: str = "adamw"
    il_weight: float = 0.2
    recipe: str = "il+a2c"       # stages.nav.train


class Attention(nn.Module):
    """Multi-head attention that also returns the raw scores averaged over heads."""

    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.dh = heads, d // heads
        self.q, self.k, self.v, self.o = (nn.Linear(d, d) for _ in range(4))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mem: torch.Tensor, mem_mask: torch.Tensor):
        B, N, _ = x.shape
        M = mem.shape[1]
        q = self.q(x).view(B, N, self.heads, self.dh).transpose(1, 2)
        k = self.k(mem).view(B, M, self.heads, self.dh).transpose(1, 2)
        v = self.v(mem).view(B, M, self.heads, self.dh).transpose(1, 2)
        scores = (q @ k.transpose(2, 3)) / math.sqrt(self.dh)          # (B, H, N, M)
        scores = scores.masked_fill(~mem_mask[:, None, None, :], float("-inf"))
        attn = self.drop(torch.softmax(scores, dim=-1))
        out = (attn @ v).transpose(1, 2).reshape(B, N, -1)
        return self.o(out), scores.mean(dim=1)


class Block(nn.Module):
    """Post-norm residual attention (+ optional FFN), as BERT's layers."""

    def __init__(self, d: int, heads: int, dropout: float, ffn: bool):
        super().__init__()
        self.att = Attention(d, heads, dropout)
        self.ln = nn.LayerNorm(d)
        self.drop = nn.Dropout(dropout)
        self.ffn = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d)) if ffn else None
        self.ln2 = nn.LayerNorm(d) if ffn else None

    def forward(self, x, mem, mem_mask):
        out, scores = self.att(x, mem, mem_mask)
        x = self.ln(x + self.drop(out))
        if self.ffn is not None:
            x = self.ln2(x + self.drop(self.ffn(x)))
        return x, scores


class CrossLayer(nn.Module):
    """``LXRTXLayer``: [state; candidates] attend to the words, then to each other, then the FFN."""

    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.cross = Block(d, heads, dropout, ffn=False)
        self.self_att = Block(d, heads, dropout, ffn=True)

    def forward(self, x, x_mask, lang, lang_mask):
        x, lang_scores = self.cross(x, lang, lang_mask)
        x, self_scores = self.self_att(x, x, x_mask)
        return x, lang_scores, self_scores


class VLNBertPolicy(Policy):
    def __init__(self, cfg: VLNBertConfig, vocab_size: int, feat_dim: int, angle_dim: int):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.embed = nn.Embedding(vocab_size, d, padding_idx=PAD_ID)
        self.position = nn.Embedding(cfg.max_words, d)
        self.embed_ln = nn.LayerNorm(d)
        self.lalayer = nn.ModuleList(Block(d, cfg.heads, cfg.dropout, ffn=True) for _ in range(cfg.lang_layers))
        self.addlayer = nn.ModuleList(CrossLayer(d, cfg.heads, cfg.dropout) for _ in range(cfg.cross_layers))
        self.vision = nn.Sequential(nn.Linear(feat_dim + angle_dim, d), nn.LayerNorm(d))
        self.stop_embedding = nn.Parameter(torch.zeros(d))
        self.action_state_project = nn.Sequential(nn.Linear(d + angle_dim, d), nn.Tanh())
        self.vis_lang_LayerNorm = nn.LayerNorm(d)
        self.state_proj = nn.Linear(2 * d, d)
        self.state_ln = nn.LayerNorm(d)
        self.drop = nn.Dropout(cfg.dropout)
        self.critic = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, 1))

    def start(self, obs: Observation, info, sup=None):
        tokens = obs.instr[:, :self.cfg.max_words]
        mask = tokens != PAD_ID
        pos = torch.arange(tokens.shape[1], device=tokens.device)
        x = self.drop(self.embed_ln(self.embed(tokens) + self.position(pos)[None]))
        for layer in self.lalayer:
            x, _ = layer(x, x, mask)
        prev = torch.zeros(len(tokens), obs.cand.angles.shape[-1], device=tokens.device)
        return {"lang": x, "lang_mask": mask, "cls": x[:, 0], "state": x[:, 0], "prev": prev}

    def act(self, state, obs: Observation, mask, sup=None):
        cand = torch.cat([masked(obs.cand.feats, mask, obs.rows), obs.cand.angles], dim=2)
        vis = self.vision(cand)
        vis = torch.cat([vis[:, :1] + self.stop_embedding, vis[:, 1:]], dim=1)
        carried = state["state"] if self.cfg.recurrent_state else state["cls"]
        s = self.action_state_project(torch.cat([carried, state["prev"]], dim=1))
        x = torch.cat([s[:, None], vis], dim=1)
        x_mask = torch.cat([torch.ones(len(s), 1, dtype=torch.bool, device=s.device), obs.cand.mask], dim=1)
        for layer in self.addlayer:
            x, lang_scores, self_scores = layer(x, x_mask, state["lang"], state["lang_mask"])
        logits = self_scores[:, 0, 1:]                                 # state -> candidates
        lang_w = torch.softmax(lang_scores[:, 0], dim=1)
        vis_w = torch.softmax(logits.masked_fill(~obs.cand.mask, float("-inf")), dim=1)
        attended_lang = (lang_w[:, :, None] * state["lang"]).sum(1)
        attended_vis = (vis_w[:, :, None] * x[:, 1:]).sum(1)
        fused = self.vis_lang_LayerNorm(attended_lang * attended_vis)
        new_state = self.state_ln(self.state_proj(torch.cat([x[:, 0], fused], dim=1)))
        value = self.critic(new_state).squeeze(1)
        return logits, value, {**state, "state": new_state, "cand_angles": obs.cand.angles}
