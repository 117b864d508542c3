"""Seed 002: SSR, object-goal navigation with semantic spatial relationships (docs/validation.md 3.5).

The paper's three modules, small:

* spatial relationships between objects (s3.3): ``location_vectors`` below, per node of the
  prior knowledge graph from the current view's detections;
* the semantic scene (s3.2, eq. 2): per node [Linear(CLIP view feature -> 64) ; the node's
  label embedding] through a 3-layer ``GCN`` (192-64-64-1) over the knowledge graph
  (``data/knowledge``, ``stages.nav.knowledge``) -> |V| values;
* reinforcement-learning navigation (s3.4): [GCN out; location vectors; target embedding 64;
  view 64] -> FC 256 ReLU -> LSTM cell 256 -> policy over the six low-level actions (FORWARD,
  LEFT, RIGHT, UP, DOWN, STOP: AI2-THOR's MoveAhead, RotateLeft/Right, LookUp/Down, DONE) and a
  value head. A2C on SSR's reward (-0.01 a step, +10 at a successful DONE), gamma 0.99, entropy
  0.01, Adam 7e-4 (the paper's 1e-4 is for far longer training), after a behaviour-cloning warm
  start on the shortest-path teacher (``pretrain_updates``; a deviation: pure RL from scratch
  does not lift off in minutes). Label embeddings are the project's CLIP text embeddings of the
  nodes' names (standing in for GloVe); an episode's target is its class's node.

Switch: ``gcn = False`` drops the semantic-scene module (its |V| values become zeros).

Options, off by default (docs/validation.md 3.5 has their measurements):

* ``depth``: the current view's 12 depth statistics (``stages.nav.viewstats``) join the FC
  input, a stand-in for the free-space cues the paper's ResNet-18 RGB features carry (40% of
  views here have no FORWARD move, and FORWARD is then a no-op); a deviation, the paper's input
  is RGB only;
* ``sample_eval``: evaluation (the module in eval mode) draws each action from the policy
  instead of taking the argmax, as the AI2-THOR actor-critic code SSR compares with does at test
  time (SAVN's ``agents/agent.py``, ``ThorAgent.action``: ``prob.multinomial(1)`` whether
  training or not). Done as argmax(logits + Gumbel noise), since ``rollout``'s greedy feedback
  takes the argmax; the noise comes from torch's global generator.

* ``location_vectors``: per node of the knowledge graph, [t, x, y, b, CS] from the current view's
  detections (SSR s3.3): t = 1 when an object of the node's class is detected, x, y the centre
  and b the area of the largest such detection (0 when none), CS the cosine similarity of the
  node's label embedding and the target's. Room nodes are never detected (t = 0).
* ``GCN``: eq. 2, H' = ReLU(A-bar H W) for the hidden layers, the last layer one value per node,
  A-bar = D^-1/2 (A + I) D^-1/2 (``stages.nav.knowledge``).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from stages.nav.agents.common import DropMode, Policy, masked
from stages.nav.env import EnvInfo, Observation
from stages.nav.spaces import Low
from stages.nav.knowledge import load_graph

DEPTH_DIM = 12  # stages.nav.viewstats.DEPTH_STATS
ACTIONS = (Low.STOP, Low.LEFT, Low.RIGHT, Low.UP, Low.DOWN, Low.FORWARD)
N_LOW = len(Low)


def location_vectors(obj_class: torch.Tensor, obj_geom: torch.Tensor, node_class: torch.Tensor,
                     cs: torch.Tensor) -> torch.Tensor:
    """(A, V, 5) vectors of one view's detections: ``obj_class`` (A, 8) mpcat40 index or -1,
    largest first (``stages.nav.viewstats``), ``obj_geom`` (A, 8, 6) area, cx, cy, w, h,
    distance; ``node_class`` (V,) the nodes' class, -1 for rooms; ``cs`` (A, V)."""
    match = (obj_class[:, None, :] == node_class[None, :, None]) & (node_class >= 0)[None, :, None]  # (A, V, 8)
    seen = match.any(dim=2)
    first = match.float().argmax(dim=2)                                                       # the largest
    g = obj_geom.gather(1, first[..., None].expand(-1, -1, obj_geom.shape[-1]))              # (A, V, 6)
    t = seen.float()
    return torch.stack([t, g[..., 1] * t, g[..., 2] * t, g[..., 0] * t, cs], dim=-1)


class GCN(nn.Module):
    """Graph convolutions over a fixed normalised adjacency ``a_norm`` (V, V): ``dims`` =
    (input, hidden..., 1) as SSR's 192-64-64-1; the output is one value per node, (B, V)."""

    def __init__(self, a_norm: torch.Tensor, dims: tuple[int, ...] = (192, 64, 64, 1)):
        super().__init__()
        self.register_buffer("a_norm", a_norm.float(), persistent=False)
        self.layers = nn.ModuleList(nn.Linear(i, o, bias=False) for i, o in zip(dims[:-1], dims[1:]))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        for k, layer in enumerate(self.layers):
            h = self.a_norm @ layer(h)
            if k < len(self.layers) - 1:
                h = torch.relu(h)
        return h.squeeze(-1)


@dataclass(frozen=True)
class SSRConfig:
    view_dim: int = 64
    target_dim: int = 64
    gcn_hidden: int = 64
    hidden: int = 256
    gcn: bool = True
    lr: float = 7e-4               # Adam
    optimizer: str = "adam"
    recipe: str = "a2c"            # stages.nav.train
    reward: str = "ssr"
    gamma: float = 0.99
    entropy_weight: float = 0.01
    pretrain_updates: int = 300    # behaviour cloning on the teacher's actions first
    pretrain: str = "imitation"
    envdrop: DropMode = "none"
    feature_dropout: float = 0.0
    depth: bool = False            # the current view's 12 depth statistics into the FC (a deviation)
    sample_eval: bool = False      # greedy evaluation samples from the policy (A3C agents' test-time sampling)


class SSRPolicy(Policy):
    space = "lowlevel"
    views = True
    objectgoal = True
    text = True

    def __init__(self, cfg: SSRConfig, vocab_size: int, feat_dim: int, angle_dim: int, text_encoder=None):
        super().__init__()
        if text_encoder is None:
            raise ValueError("SSR needs a text encoder for its label embeddings (the dataset's CLIP)")
        self.cfg = cfg
        kg = load_graph()
        names = [n.replace("_", " ") for n in kg.names]
        with torch.no_grad():
            labels = torch.as_tensor(text_encoder(names), dtype=torch.float32)
        labels = labels / labels.norm(dim=1, keepdim=True).clamp(min=1e-6)
        self.register_buffer("labels", labels, persistent=False)                     # (V, E)
        self.register_buffer("node_class", torch.tensor([-1 if c is None else c for c in kg.mpcat40]),
                             persistent=False)
        # mpcat40 index -> node (the target's); -1 for classes the graph lacks.
        lookup = torch.full((64,), -1, dtype=torch.long)
        for i, c in enumerate(kg.mpcat40):
            if c is not None:
                lookup[c] = i
        self.register_buffer("class_node", lookup, persistent=False)
        V, E = labels.shape
        self.view_proj = nn.Sequential(nn.Linear(feat_dim, cfg.view_dim), nn.ReLU())
        self.gcn = GCN(torch.from_numpy(kg.normalized()), (cfg.view_dim + E, cfg.gcn_hidden, cfg.gcn_hidden, 1))
        self.target = nn.Sequential(nn.Linear(E, cfg.target_dim), nn.ReLU())
        extra = DEPTH_DIM if cfg.depth else 0
        self.fc = nn.Sequential(nn.Linear(V + 5 * V + cfg.target_dim + cfg.view_dim + extra, cfg.hidden), nn.ReLU())
        self.cell = nn.LSTMCell(cfg.hidden, cfg.hidden)
        self.policy = nn.Linear(cfg.hidden, len(ACTIONS))
        self.value = nn.Linear(cfg.hidden, 1)
        self.register_buffer("actions", torch.tensor([int(a) for a in ACTIONS]), persistent=False)

    def start(self, obs: Observation, info: EnvInfo, sup=None):
        node = self.class_node[obs.goal_class.clamp(min=0)]
        if (node < 0).any() or (obs.goal_class < 0).any():
            raise ValueError("an episode's target class is not a node of the knowledge graph")
        A, H = len(node), self.cfg.hidden
        target = self.labels[node]                                               # (A, E)
        z = torch.zeros(A, H, device=target.device)
        return {"target": target, "cs": target @ self.labels.T, "h": z, "c": z.clone()}

    def act(self, state, obs: Observation, mask, sup=None):
        A = len(obs)
        ar = torch.arange(A, device=obs.node.device)
        view = self.view_proj(masked(obs.view_feats, mask, obs.rows)[ar, obs.view].float()[:, None])[:, 0]
        loc = location_vectors(obs.objects.cls[ar, obs.view], obs.objects.geom[ar, obs.view], self.node_class, state["cs"])
        V = len(self.labels)
        if self.cfg.gcn:
            nodes = torch.cat([view[:, None].expand(-1, V, -1), self.labels[None].expand(A, -1, -1)], dim=2)
            scene = self.gcn(nodes)
        else:
            scene = torch.zeros(A, V, device=view.device)
        parts = [scene, loc.flatten(1), self.target(state["target"]), view]
        if self.cfg.depth:
            parts.append(obs.depth[ar, obs.view].float())
        x = self.fc(torch.cat(parts, dim=1))
        h, c = self.cell(x, (state["h"], state["c"]))
        logits = torch.full((A, N_LOW), float("-inf"), device=h.device)
        scores = self.policy(h).float()  # fp32 under autocast
        if self.cfg.sample_eval and not self.training:
            # argmax(logits + Gumbel noise) is a draw from softmax(logits): the greedy walk samples.
            u = torch.rand(scores.shape, device=scores.device).clamp(1e-9, 1 - 1e-9)
            scores = scores - torch.log(-torch.log(u))
        logits[:, self.actions] = scores
        return logits, self.value(h).squeeze(1), {**state, "h": h, "c": c}

    def remember(self, state, obs: Observation, action: torch.Tensor):
        return state

    def select(self, state, keep: torch.Tensor):
        return {k: v[keep] for k, v in state.items()}
