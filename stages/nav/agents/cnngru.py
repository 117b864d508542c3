"""Seed 000: CNN + GRU multimodal fusion for a sweeping robot (docs/validation.md 3.3).

The paper's modules, sized as it gives them where it does:

* instruction feature extraction: word embeddings (128) through a GRU; S = its last hidden state;
* image feature extraction, egocentric (the current view only): three attention blocks queried
  by S (the paper's eq. 4): over the top 8 object detections of the view (each [mpcat40
  embedding 32; area, box, distance] -> 64; the paper's Faster R-CNN), over the RGB "cells" and
  over the depth "cells". The cells, which stand in for the positions of a CNN feature map, are
  the 3 x 3 block of views around the current heading and elevation (90 x 90 deg): their
  CLIP-like features for RGB and their 12 depth statistics for depth;
* decision reasoning: [S; V_b; V_r; V_d] (512, dropout 0.2) with the previous action's
  embedding (128) -> FC 128 -> a GRU cell (h_0 = 0) -> FC -> the paper's five actions FORWARD,
  BACKWARD, LEFT, RIGHT, STOP through the low-level action space; a progress head (the
  sigmoid of FC(H_t)) regresses the fraction of the shortest path done (weight 0.5, a choice).

Training is the paper's: cross-entropy to the teacher's action with scheduled teacher forcing
(``recipe = "scheduled"``, p(teacher) 1 -> 0.5), Adam 1e-3, batch 32. Switches for the paper's
ablations: ``rnn = "lstm"`` (AE1), ``attention = False`` (AE2: the blocks average their items),
``objects = False`` (AE3: no detections, V_b = 0).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from schemas.views import N_VIEWS
from stages.lib.text import PAD_ID
from stages.nav.agents.common import DropMode, Policy, masked
from stages.nav.env import EnvInfo, Observation, Supervision
from stages.nav.spaces import Low, view_block
from stages.nav.viewstats import DEPTH_STATS, OBJECT_GEOM
from stages.world.catalog import MPCAT40

ACTIONS = (Low.STOP, Low.LEFT, Low.RIGHT, Low.FORWARD, Low.BACKWARD)
"""The paper's five actions, in ``Low`` values (the agent never looks up or down)."""
N_LOW = len(Low)
START = N_LOW
"""The previous-action index of the first step."""
DEPTH_SCALE = 5.0
"""Metres -> about unit scale for the depth statistics and the detections' distances."""
_BLOCK = torch.from_numpy(view_block(list(range(N_VIEWS))))  # (36, 9) cells of each view


@dataclass(frozen=True)
class CNNGRUConfig:
    word_dim: int = 128
    hidden: int = 128
    class_dim: int = 32
    object_dim: int = 64
    dropout: float = 0.2
    rnn: Literal["gru", "lstm"] = "gru"
    attention: bool = True
    objects: bool = True
    progress_weight: float = 0.5
    final_teacher_prob: float = 0.5
    lr: float = 1e-3               # Adam, the paper's
    optimizer: str = "adam"
    recipe: str = "scheduled"      # stages.nav.train
    envdrop: DropMode = "none"     # the paper uses no feature dropout
    feature_dropout: float = 0.0


class QueryAttention(nn.Module):
    """Att(S, X): a bilinear score of each item against the query, softmax, weighted sum ->
    ``out`` dims; without ``attention`` the valid items are averaged (ablation AE2)."""

    def __init__(self, query_dim: int, item_dim: int, out: int, attention: bool):
        super().__init__()
        self.score = nn.Linear(query_dim, item_dim, bias=False)
        self.proj = nn.Sequential(nn.Linear(item_dim, out), nn.ReLU())
        self.attention = attention

    def forward(self, query: torch.Tensor, items: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        if self.attention:
            logits = torch.bmm(items, self.score(query)[:, :, None]).squeeze(2)
        else:
            logits = torch.zeros(items.shape[:2], device=items.device)
        logits = logits.masked_fill(~valid, float("-inf"))
        w = torch.softmax(logits, dim=1).nan_to_num(0.0)  # a row with no valid item attends to nothing
        return self.proj(torch.bmm(w[:, None], items).squeeze(1))


class CNNGRUPolicy(Policy):
    space = "lowlevel"
    backward = True
    views = True

    def __init__(self, cfg: CNNGRUConfig, vocab_size: int, feat_dim: int, angle_dim: int):
        super().__init__()
        self.cfg = cfg
        H = cfg.hidden
        rnn = nn.GRU if cfg.rnn == "gru" else nn.LSTM
        cell = nn.GRUCell if cfg.rnn == "gru" else nn.LSTMCell
        self.embed = nn.Embedding(vocab_size, cfg.word_dim, padding_idx=PAD_ID)
        self.encoder = rnn(cfg.word_dim, H, batch_first=True)
        self.class_embed = nn.Embedding(len(MPCAT40) + 1, cfg.class_dim)  # + the empty slot
        self.object = nn.Sequential(nn.Linear(cfg.class_dim + len(OBJECT_GEOM), cfg.object_dim), nn.ReLU())
        self.att_objects = QueryAttention(H, cfg.object_dim, H, cfg.attention)
        self.att_rgb = QueryAttention(H, feat_dim, H, cfg.attention)
        self.att_depth = QueryAttention(H, len(DEPTH_STATS), H, cfg.attention)
        self.drop = nn.Dropout(cfg.dropout)
        self.action_embed = nn.Embedding(N_LOW + 1, H)
        self.fc = nn.Sequential(nn.Linear(5 * H, H), nn.ReLU())
        self.cell = cell(H, H)
        self.logits = nn.Linear(H, len(ACTIONS))
        self.progress = nn.Linear(H, 1)
        self.register_buffer("actions", torch.tensor([int(a) for a in ACTIONS]), persistent=False)
        self.register_buffer("block", _BLOCK.clone(), persistent=False)

    def start(self, obs: Observation, info: EnvInfo, sup: Supervision | None = None):
        tokens, lengths = obs.instr, obs.instr_len
        packed = nn.utils.rnn.pack_padded_sequence(self.drop(self.embed(tokens)).float(), lengths.cpu(),
                                                   batch_first=True, enforce_sorted=False)
        with torch.autocast(tokens.device.type, enabled=False):  # oneDNN's RNNs are fp32 on most CPUs
            _, last = self.encoder(packed)
        S = (last[0] if isinstance(last, tuple) else last)[-1]
        A, H = len(tokens), self.cfg.hidden
        state = {"S": S, "h": torch.zeros(A, H, device=S.device),
                 "prev": torch.full((A,), START, dtype=torch.long, device=S.device)}
        if sup is not None:  # the progress monitor's label: the start's distance to the goal
            state["d0"] = sup.dist_to_goal().clamp(min=1e-3).float()
        if self.cfg.rnn == "lstm":
            state["c"] = torch.zeros(A, H, device=S.device)
        return state

    def act(self, state, obs: Observation, mask, sup: Supervision | None = None):
        S = state["S"]
        A = len(S)
        ar = torch.arange(A, device=S.device)
        cells = self.block[obs.view]                                     # (A, 9)
        rgb = masked(obs.view_feats, mask, obs.rows)[ar[:, None], cells].float()
        depth = obs.depth[ar[:, None], cells] / DEPTH_SCALE
        all_cells = torch.ones(cells.shape, dtype=torch.bool, device=S.device)
        V_r = self.att_rgb(S, rgb, all_cells)
        V_d = self.att_depth(S, depth, all_cells)
        if self.cfg.objects:
            cls = obs.objects.cls[ar, obs.view]                             # (A, 8), -1 empty
            geom = obs.objects.geom[ar, obs.view].clone()
            geom[..., -1] = geom[..., -1] / DEPTH_SCALE
            items = self.object(torch.cat([self.class_embed(cls + 1), geom], dim=2))
            V_b = self.att_objects(S, items, cls >= 0)
        else:
            V_b = torch.zeros_like(V_r)
        x = torch.cat([self.drop(torch.cat([S, V_b, V_r, V_d], dim=1)), self.action_embed(state["prev"])], dim=1)
        x = self.fc(x)
        new = dict(state)
        if self.cfg.rnn == "lstm":
            new["h"], new["c"] = self.cell(x, (state["h"], state["c"]))
        else:
            new["h"] = self.cell(x, state["h"])
        logits = torch.full((A, N_LOW), float("-inf"), device=S.device)
        logits[:, self.actions] = self.logits(self.drop(new["h"])).float()  # fp32 under autocast
        if sup is not None:
            # The progress monitor: the fraction of the start's distance to the goal covered so far.
            done = (1.0 - sup.dist_to_goal().float() / state["d0"]).clamp(0.0, 1.0)
            pred = torch.sigmoid(self.progress(new["h"])).squeeze(1)
            new["aux"] = self.cfg.progress_weight * ((pred - done) ** 2).sum()
        return logits, torch.zeros(A, device=S.device), new

    def remember(self, state, obs: Observation, action: torch.Tensor):
        return {**state, "prev": action}

    def select(self, state, keep: torch.Tensor):
        return {k: v[keep] for k, v in state.items()}
