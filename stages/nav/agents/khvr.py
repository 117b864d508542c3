"""Seed 003: VLN-KHVR, a knowledge- and history-aware visual representation (docs/validation.md 3.6).

Adapted from continuous VLN-CE to the graph: ETP's waypoints are the graph's neighbours, the
agent plans on its topological map (``topo`` action space: any map node or STOP, walked over
the map's edges), and the KHVR module builds each visited node's feature:

* extraction (eqs 1-3): f^r the 36 view features, f^d their 36 x 12 depth statistics, f^k for
  each level view the top m = 5 knowledge sentences (``data/knowledge``) by cosine similarity of
  the view feature and the sentences' CLIP text embeddings (``stages.nav.knowledge.retrieve``),
  f^h the visited map nodes' features + a step embedding + their direction from here;
* filtering (eqs 4-5): M = f^k W_k (f^w W_w)^T over items x words; eq. 5's shapes do not close
  as printed, so (docs/validation.md 3.6) an item's weight is the softmax over items of its max over
  words of M / sqrt(d), and f~ = weight * f (the same for the history);
* interaction (eqs 6-7): two cross-attention layers, knowledge <-> history (the knowledge side
  without a feed-forward block, for speed), then pooling guided by the instruction's first token;
* aggregation (eq 8): f^img = FFN_fusion(f^fusion) + FFN_rgb(f^r) + FFN_depth(f^d), the node's
  feature in the map from then on.

The planner is a small ETP / DUET: a 2-layer text encoder, a 2-layer graph encoder over [STOP;
map nodes] (self-attention with a shortest-distance bias, cross-attention to the words), a
score per node. Unvisited map nodes carry the mean feature of the views that saw them.
Training: IL with the map teacher (DUET's demonstrator) with sampled actions mixed in
(``recipe = "scheduled"``, teacher share 1 -> 0.5), AdamW 2e-4. Switches (Table II):
``knowledge = False``, ``history = False``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from stages.lib.text import PAD_ID
from stages.nav.agents.common import DropMode, Policy, masked
from stages.nav.agents.vlnbert import Block
from stages.nav.env import EnvInfo, Observation
from stages.nav.knowledge import load_sentences, retrieve
from stages.nav.viewstats import DEPTH_STATS


@dataclass(frozen=True)
class KHVRConfig:
    d_model: int = 128
    heads: int = 4
    text_layers: int = 2
    interaction_layers: int = 2
    graph_layers: int = 2
    items: int = 5                 # m: knowledge sentences per view
    max_words: int = 80
    max_steps: int = 16            # step embeddings
    dropout: float = 0.1
    knowledge: bool = True
    history: bool = True
    lr: float = 2e-4               # AdamW
    optimizer: str = "adamw"
    recipe: str = "scheduled"      # stages.nav.train
    final_teacher_prob: float = 0.5
    envdrop: DropMode = "none"
    feature_dropout: float = 0.0


def filter_items(items: torch.Tensor, words: torch.Tensor, word_mask: torch.Tensor, w_items: nn.Linear,
                 w_words: nn.Linear, item_mask: torch.Tensor | None = None) -> torch.Tensor:
    """Eqs 4-5 as docs/validation.md 3.6 reads them: items (A, N, d) weighted by the softmax over items
    of their best match with any word."""
    m = w_items(items) @ w_words(words).transpose(1, 2) / math.sqrt(items.shape[-1])   # (A, N, L)
    best = m.masked_fill(~word_mask[:, None, :], float("-inf")).amax(dim=2)
    if item_mask is not None:
        best = best.masked_fill(~item_mask, float("-inf"))
    weight = torch.softmax(best, dim=1).nan_to_num(0.0)
    return weight[..., None] * items


class KHVRPolicy(Policy):
    space = "topo"
    views = True
    text = True

    def __init__(self, cfg: KHVRConfig, vocab_size: int, feat_dim: int, angle_dim: int, text_encoder=None):
        super().__init__()
        if text_encoder is None:
            raise ValueError("VLN-KHVR needs a text encoder for its knowledge sentences (the dataset's CLIP)")
        self.cfg = cfg
        d = cfg.d_model
        with torch.no_grad():
            kb = torch.as_tensor(text_encoder(load_sentences()), dtype=torch.float32)
        self.register_buffer("kb", kb, persistent=False)                               # (S, E)
        self.embed = nn.Embedding(vocab_size, d, padding_idx=PAD_ID)
        self.position = nn.Embedding(cfg.max_words, d)
        self.embed_ln = nn.LayerNorm(d)
        self.encoder = nn.ModuleList(Block(d, cfg.heads, cfg.dropout, ffn=True) for _ in range(cfg.text_layers))
        self.rgb = nn.Linear(feat_dim + angle_dim, d)
        self.depth = nn.Linear(len(DEPTH_STATS) + angle_dim, d)
        self.know = nn.Linear(kb.shape[1] + angle_dim, d)
        self.step_embed = nn.Embedding(cfg.max_steps + 1, d)
        self.hist_pos = nn.Linear(angle_dim, d)
        self.filter_k, self.filter_h, self.filter_w = (nn.Linear(d, d, bias=False) for _ in range(3))
        self.k_to_h = nn.ModuleList(Block(d, cfg.heads, cfg.dropout, ffn=False) for _ in range(cfg.interaction_layers))
        self.h_to_k = nn.ModuleList(Block(d, cfg.heads, cfg.dropout, ffn=True) for _ in range(cfg.interaction_layers))
        self.pool_q = nn.Linear(d, d, bias=False)
        ffn = lambda: nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, d))  # noqa: E731
        self.ffn_fusion, self.ffn_rgb, self.ffn_depth = ffn(), ffn(), ffn()
        self.unvisited = nn.Linear(feat_dim, d)
        self.node_angle = nn.Linear(angle_dim, d)
        self.stop_token = nn.Parameter(torch.zeros(d))
        self.graph = nn.ModuleList(nn.ModuleList([Block(d, cfg.heads, cfg.dropout, ffn=False),
                                                  Block(d, cfg.heads, cfg.dropout, ffn=True)])
                                   for _ in range(cfg.graph_layers))
        self.dist_bias = nn.Parameter(torch.tensor(0.1))
        self.score = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, 1))

    def start(self, obs: Observation, info: EnvInfo, sup=None):
        tokens = obs.instr[:, :self.cfg.max_words]
        mask = tokens != PAD_ID
        pos = torch.arange(tokens.shape[1], device=tokens.device)
        x = self.embed_ln(self.embed(tokens) + self.position(pos)[None])
        for layer in self.encoder:
            x, _ = layer(x, x, mask)
        A, d = len(tokens), self.cfg.d_model
        cap = info.max_steps * (1 + info.kmax) + 2
        return {"words": x, "word_mask": mask, "node_feat": torch.zeros(A, cap, d, device=x.device)}

    def _khvr(self, state, obs: Observation, mask) -> torch.Tensor:
        """f^img of the current node (A, d): eqs 1-8."""
        words, wmask = state["words"], state["word_mask"]
        A = len(obs)
        views = masked(obs.view_feats, mask, obs.rows).float()                            # (A, 36, D)
        f_r = self.rgb(torch.cat([views, obs.view_angles], dim=2))
        f_d = self.depth(torch.cat([obs.depth, obs.view_angles], dim=2))
        parts = []
        if self.cfg.knowledge:
            # The level views' knowledge (12 x m items): the up / down rows mostly repeat it and
            # would triple the interaction's cost.
            level = slice(12, 24)
            idx, _ = retrieve(obs.view_feats[:, level], self.kb, self.cfg.items)          # (A, 12, m)
            k = self.kb[idx]                                                               # (A, 12, m, E)
            ang = obs.view_angles[:, level, None].expand(-1, -1, k.shape[2], -1)
            f_k = self.know(torch.cat([k, ang], dim=3)).flatten(1, 2)                      # (A, 36 m, d)
            parts.append(("k", filter_items(f_k, words, wmask, self.filter_k, self.filter_w)))
        if self.cfg.history:
            M1 = obs.map.node.shape[1]
            visited = obs.map.visited.clone()
            visited[torch.arange(A), obs.map.current] = False                              # the map before this step
            step = obs.map.step.clamp(min=0, max=self.cfg.max_steps)
            f_h = state["node_feat"][:, :M1] + self.step_embed(step) + self.hist_pos(obs.map.angles)
            f_h = filter_items(f_h, words, wmask, self.filter_h, self.filter_w, visited)
            parts.append(("h", f_h, visited))
        if len(parts) == 2:
            (_, f_k), (_, f_h, hmask) = parts
            kmask = torch.ones(f_k.shape[:2], dtype=torch.bool, device=f_k.device)
            any_h = hmask.any(dim=1)
            hmask_safe = hmask | ~any_h[:, None]   # the first step has no history: attend to zeros
            for a, b in zip(self.k_to_h, self.h_to_k):
                f_k, f_h = a(f_k, f_h, hmask_safe)[0], b(f_h, f_k, kmask)[0]
            tokens, tmask = torch.cat([f_k, f_h], dim=1), torch.cat([kmask, hmask], dim=1)
        elif parts:
            tokens = parts[0][1]
            tmask = parts[0][2] if parts[0][0] == "h" else torch.ones(tokens.shape[:2], dtype=torch.bool,
                                                                        device=tokens.device)
        else:
            tokens = torch.zeros(A, 1, self.cfg.d_model, device=views.device)
            tmask = torch.zeros(A, 1, dtype=torch.bool, device=views.device)
        # Eq. 7: pooling guided by the instruction's first token.
        logits = (tokens @ self.pool_q(words[:, 0])[:, :, None]).squeeze(2).masked_fill(~tmask, float("-inf"))
        w = torch.softmax(logits, dim=1).nan_to_num(0.0)
        fusion = (w[..., None] * tokens).sum(dim=1)
        return self.ffn_fusion(fusion) + self.ffn_rgb(f_r.mean(dim=1)) + self.ffn_depth(f_d.mean(dim=1))

    def act(self, state, obs: Observation, mask, sup=None):
        A = len(obs)
        ar = torch.arange(A, device=obs.node.device)
        node_feat = state["node_feat"].clone()
        node_feat[ar, obs.map.current] = self._khvr(state, obs, mask).to(node_feat.dtype)
        M1 = obs.map.node.shape[1]
        seen = self.unvisited(masked(obs.map.feats, mask, obs.rows).float())
        feat = torch.where(obs.map.visited[..., None], node_feat[:, :M1], seen)
        step = obs.map.step.clamp(min=0, max=self.cfg.max_steps)
        x = feat + self.node_angle(obs.map.angles) + self.step_embed(step)
        x = torch.cat([x[:, :1] * 0 + self.stop_token, x[:, 1:]], dim=1)
        bias = -self.dist_bias * obs.map.dist.float()                                   # (A, 1+M, 1+M)
        for cross, self_att in self.graph:
            x, _ = cross(x, state["words"], state["word_mask"])
            x = self._biased_self(self_att, x, obs.map.mask, bias)
        logits = self.score(x).squeeze(2)
        return logits, torch.zeros(A, device=x.device), {**state, "node_feat": node_feat}

    @staticmethod
    def _biased_self(block: Block, x: torch.Tensor, mask: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """Self-attention over the map nodes with a shortest-distance bias (ETP / DUET), then FFN."""
        att = block.att
        B, N, _ = x.shape
        q = att.q(x).view(B, N, att.heads, att.dh).transpose(1, 2)
        k = att.k(x).view(B, N, att.heads, att.dh).transpose(1, 2)
        v = att.v(x).view(B, N, att.heads, att.dh).transpose(1, 2)
        scores = (q @ k.transpose(2, 3)) / math.sqrt(att.dh) + bias[:, None]
        scores = scores.masked_fill(~mask[:, None, None, :], float("-inf"))
        out = (att.drop(torch.softmax(scores, dim=-1)) @ v).transpose(1, 2).reshape(B, N, -1)
        x = block.ln(x + block.drop(att.o(out)))
        return block.ln2(x + block.drop(block.ffn(x)))

    def remember(self, state, obs: Observation, action: torch.Tensor):
        return state

    def select(self, state, keep: torch.Tensor):
        return {k: v[keep] for k, v in state.items()}
