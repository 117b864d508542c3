"""Seed 001: KIM-Net, key information matching and self-correction (docs/validation.md 3.4).

* Entity abstraction (s3.2): landmark phrases of the instruction, from the project's own
  vocabulary (``stages.world.catalog``: spoken object names, mpcat40 names and room types),
  matched longest-first, become X1, X2, ... in order of mention; the encoder (a BiLSTM) reads
  the anonymised words, and an entity table maps each X_i to its category's embedding.
* Vision-instruction matching (s3.3, eq. 4): the next unmatched object entity X_k attends over
  the panorama's detections (<= 8 per view); an adaptive-computation LSTM cell (<= 3 ponder
  steps, ponder cost 0.01) gives Psi_t = P(landmark X_k reached). Its label is 1 at X_k's
  landmark: the gold-path viewpoint (at or after the previous landmark) that sees an object of
  X_k's class closest. Room entities are read by the encoder but are not landmarks (rooms are
  not detections).
* Trajectory-instruction matching (s3.3.1, eq. 5): the path walked since the last landmark is
  rasterised (``raster_paths``) and read by a small CNN and an LSTM cell with attention over
  the words: phi_t = P(on track), labelled 1 while the agent is within 3 m of the gold path's
  segment between the last landmark and the next.
* Action prediction (s3.3.2): the panoramic follower of 3.1 whose candidate query is gated by
  the two matchers, ``c_t = lambda * Psi_t * c_vis + phi_t * c_traj`` (lambda = 0.75).
* Self-correction at inference (s1, s6): when phi_t < 0.5 twice in a row, walk back to the last
  landmark (every edge counts in TL) and choose again without the branch taken, at most twice.

Training (s3.4): the matching modules alone first (``pretrain_updates``, BCE), then everything,
Loss_all = L_vision + L_track + L_action, moving towards the paper's student forcing by a
schedule: the teacher's action is taken with a probability falling linearly from 1 to
``final_teacher_prob`` = 0.5, as seed 000's (``recipe = "scheduled"``). A deviation, measured on
the validation-sized dataset within the 240 s budget: pure student forcing (``recipe =
"student"``) barely learnt (IL loss 1.50 -> 1.41 in 300 updates, val_unseen SR 18%), and a
schedule down to 0 taught the agent never to stop (val_unseen TL 30 m: every run used all 15
decisions; SR 17-20%, after 38% a third of the way through).

Switches: ``lam`` (the paper's Table 2 sweep), ``self_correction``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from stages.lib.text import PAD_ID, Tokenizer, split_words
from stages.nav.agents.common import SUCCESS_M, DropMode, Policy, SoftDotAttention, masked
from stages.nav.agents.envdrop import InstructionEncoder, PanoramicDecoder
from stages.nav.env import STOP, EnvInfo, Observation, Supervision
from stages.nav.viewstats import OBJECT_GEOM
from stages.world.catalog import CATEGORIES, MPCAT40, MPCAT40_INDEX, ROOM_TYPES
from stages.world.lexicon import plural

MAX_ENTITIES = 8
N_CLASSES = len(MPCAT40)
"""Entity categories: the mpcat40 classes, then the room types (N_CLASSES + i)."""
RASTER = 32
RASTER_CELL_M = 0.5
"""The path memory: 32 x 32 pixels of 0.5 m (+-8 m), the scale doubling until the path fits."""
_NOT_OBJECTS = {"void", "wall", "floor", "ceiling", "unlabeled", "misc", "objects"}


def entity_vocabulary() -> dict[tuple[str, ...], int]:
    """Phrase (words) -> entity category: spoken object names and mpcat40 names -> their mpcat40
    class, room types -> N_CLASSES + i."""
    out: dict[tuple[str, ...], int] = {}
    for cls, words in CATEGORIES.values():
        if cls not in _NOT_OBJECTS:
            out[tuple(split_words(words))] = MPCAT40_INDEX[cls]
    for name, _ in MPCAT40:
        if name not in _NOT_OBJECTS:
            out.setdefault(tuple(split_words(name.replace("_", " "))), MPCAT40_INDEX[name])
    for i, room in enumerate(ROOM_TYPES):
        out[tuple(split_words(room))] = N_CLASSES + i
    # "the armchairs", "the two beds": a group is its class too
    for phrase, cat in list(out.items()):
        out.setdefault(tuple(split_words(plural(" ".join(phrase)))), cat)
    return out


def find_entities(seq: Sequence, phrases: dict[tuple, int], max_entities: int = MAX_ENTITIES) -> list[tuple[int, int, int]]:
    """(start, end, category) of each entity phrase in ``seq``, longest match first at each
    position, left to right, at most ``max_entities``."""
    longest = max((len(p) for p in phrases), default=0)
    out, i = [], 0
    while i < len(seq) and len(out) < max_entities:
        for n in range(min(longest, len(seq) - i), 0, -1):
            cat = phrases.get(tuple(seq[i:i + n]))
            if cat is not None:
                out.append((i, i + n, cat))
                i += n
                break
        else:
            i += 1
    return out


def abstract_words(text: str) -> tuple[list[str], list[int]]:
    """The instruction's words with entity phrases replaced by X1, X2, ... and the entities'
    categories (numbering starts again in each instruction)."""
    words = split_words(text)
    spans = find_entities(words, entity_vocabulary())
    out, last = [], 0
    for k, (a, b, _) in enumerate(spans):
        out += words[last:a] + [f"X{k + 1}"]
        last = b
    return out + words[last:], [c for _, _, c in spans]


def raster_paths(points: torch.Tensor, lengths: torch.Tensor, size: int = RASTER,
                 cell: float = RASTER_CELL_M) -> tuple[torch.Tensor, torch.Tensor]:
    """((A, 2, size, size) images, (A,) metres per pixel) of paths ``points`` (A, T, 2), x right
    and y up, of ``lengths`` points each: channel 0 the polyline, drawn from the image centre
    (the first point), channel 1 a 3 x 3 square at the start. The scale starts at ``cell`` and
    doubles until every point fits (s3.3.1)."""
    A, T, _ = points.shape
    dev = points.device
    rel = points - points[:, :1]
    valid = torch.arange(T, device=dev)[None, :] < lengths[:, None]
    extent = (rel.abs().amax(dim=2) * valid).amax(dim=1)
    half = size // 2
    fit = (half - 1) * cell
    doublings = torch.ceil(torch.log2((extent / fit).clamp(min=1.0)))
    scale = cell * torch.pow(2.0, doublings)
    # Sample each segment at quarter-pixel steps; a one-point path is its start pixel.
    t = torch.linspace(0, 1, 4 * size, device=dev)
    p0, p1 = rel[:, :-1], rel[:, 1:]
    seg = p0[:, :, None] + t[None, None, :, None] * (p1 - p0)[:, :, None]        # (A, T-1, S, 2)
    seg_valid = (torch.arange(T - 1, device=dev)[None, :] < (lengths - 1)[:, None])[:, :, None].expand(-1, -1, len(t))
    pts = torch.cat([seg.reshape(A, -1, 2), rel[:, :1]], dim=1) / scale[:, None, None]
    ok = torch.cat([seg_valid.reshape(A, -1), torch.ones(A, 1, dtype=torch.bool, device=dev)], dim=1)
    col = (half + pts[..., 0]).floor().long().clamp(0, size - 1)
    row = (half - pts[..., 1]).floor().long().clamp(0, size - 1)
    img = torch.zeros(A, 2, size, size, device=dev)
    a = torch.arange(A, device=dev)[:, None].expand_as(col)
    img[a[ok], torch.zeros_like(col[ok]), row[ok], col[ok]] = 1.0
    img[:, 1, half - 1:half + 2, half - 1:half + 2] = 1.0
    return img, scale


@dataclass(frozen=True)
class KIMNetConfig:
    word_dim: int = 128
    enc_hidden: int = 128          # per direction: ctx is 2 x 128
    hidden: int = 256
    match_dim: int = 128
    entity_dim: int = 64
    class_dim: int = 32
    action_dim: int = 64
    dropout: float = 0.5
    lam: float = 0.75
    self_correction: bool = True
    ponder_steps: int = 3
    ponder_cost: float = 0.01
    pretrain_updates: int = 300
    pretrain: str = "matching"     # stages.nav.train
    lr: float = 5e-4               # Adam (the paper gives none)
    optimizer: str = "adam"
    recipe: str = "scheduled"      # stages.nav.train; "student" is the paper's from the start
    final_teacher_prob: float = 0.5
    envdrop: DropMode = "none"
    feature_dropout: float = 0.0


class ACTCell(nn.Module):
    """An LSTM cell with adaptive computation time (Graves 2016), at most ``steps`` ponder
    steps: the output is the halting-weighted mean of the ponder steps' hidden states, and the
    ponder cost is the number of steps taken plus the remainder."""

    def __init__(self, dim_in: int, hidden: int, steps: int):
        super().__init__()
        self.cell = nn.LSTMCell(dim_in + 1, hidden)
        self.halt = nn.Linear(hidden, 1)
        self.steps = steps

    def forward(self, x: torch.Tensor, hc: tuple[torch.Tensor, torch.Tensor]):
        h, c = hc
        A = len(x)
        total = torch.zeros(A, device=x.device)
        running = torch.ones(A, dtype=torch.bool, device=x.device)
        out_h, out_c = torch.zeros_like(h), torch.zeros_like(c)
        cost = torch.zeros(A, device=x.device)
        for n in range(self.steps):
            flag = torch.full((A, 1), 1.0 if n == 0 else 0.0, device=x.device)
            h, c = self.cell(torch.cat([x, flag], dim=1), (h, c))
            p = torch.sigmoid(self.halt(h)).squeeze(1)
            last = (total + p >= 1.0 - 1e-2) | (n == self.steps - 1)
            w = torch.where(last, 1.0 - total, p) * running
            out_h, out_c = out_h + w[:, None] * h, out_c + w[:, None] * c
            cost = cost + running.float() * torch.where(last, 1.0 - total + (n + 1), torch.zeros_like(p))
            total = total + w
            running = running & ~last
        return out_h, out_c, cost


class KIMNetPolicy(Policy):
    space = "panoramic"
    views = True

    def __init__(self, cfg: KIMNetConfig, vocab_size: int, feat_dim: int, angle_dim: int):
        super().__init__()
        self.cfg = cfg
        d = feat_dim + angle_dim
        M = cfg.match_dim
        self.vocab_size = vocab_size
        # EnvDrop's encoder and decoder (s3.3.2), built in the order that fixes the initial weights.
        self.encoder = InstructionEncoder(vocab_size + MAX_ENTITIES, cfg.word_dim, cfg.enc_hidden, cfg.hidden)
        ctx = 2 * cfg.enc_hidden
        self.drop = nn.Dropout(cfg.dropout)
        # Entities and detections.
        self.entity_embed = nn.Embedding(N_CLASSES + len(ROOM_TYPES) + 1, cfg.entity_dim)  # last: "none left"
        self.class_embed = nn.Embedding(N_CLASSES + 1, cfg.class_dim)
        self.detection = nn.Linear(cfg.class_dim + len(OBJECT_GEOM) + angle_dim, cfg.entity_dim)
        self.q_vis = nn.Sequential(nn.Linear(cfg.entity_dim, M), nn.ReLU())
        self.k_vis = nn.Sequential(nn.Linear(cfg.entity_dim, M), nn.ReLU())
        self.psi_cell = ACTCell(M + cfg.entity_dim, M, cfg.ponder_steps)
        self.psi_out = nn.Linear(M, 1)
        # The path memory.
        self.cnn = nn.Sequential(nn.Conv2d(2, 16, 3, stride=2, padding=1), nn.ReLU(),
                                 nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
                                 nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten(),
                                 nn.Linear(64 * (RASTER // 8) ** 2, M), nn.ReLU())
        self.phi_cell = nn.LSTMCell(M, M)
        self.phi_att = SoftDotAttention(M, ctx, output=False)
        self.phi_out = nn.Linear(M + ctx, 1)
        # The follower.
        self.decoder = PanoramicDecoder(d, angle_dim, cfg.action_dim, cfg.hidden, ctx)
        self.c_vis = nn.Linear(d, M)
        self.c_traj = nn.Linear(M, M)
        self.query = nn.Sequential(nn.Linear(cfg.hidden + M, cfg.hidden), nn.Tanh())
        self.candidate_att_layer = SoftDotAttention(cfg.hidden, d, output=False)
        self.stop_embedding = nn.Parameter(torch.zeros(d))
        self._phrases: tuple[Tokenizer, dict] | None = None

    # -- the instruction -----------------------------------------------------------------------

    def abstract_tokens(self, tokens: torch.Tensor, tokenizer: Tokenizer) -> tuple[torch.Tensor, torch.Tensor]:
        """(tokens with each entity phrase replaced by the id of X_k, (A, MAX_ENTITIES) entity
        categories, -1 past the last). A phrase of k words keeps its length: X_k, then PAD."""
        if self._phrases is None or self._phrases[0] is not tokenizer:
            ids = {tuple(tokenizer.index.get(w, -1) for w in p): c for p, c in entity_vocabulary().items()}
            self._phrases = (tokenizer, {p: c for p, c in ids.items() if -1 not in p})
        phrases = self._phrases[1]
        out = tokens.clone()
        cats = torch.full((len(tokens), MAX_ENTITIES), -1, dtype=torch.long)
        for r, row in enumerate(tokens.tolist()):
            for k, (a, b, c) in enumerate(find_entities(row, phrases)):
                out[r, a] = self.vocab_size + k
                out[r, a + 1:b] = PAD_ID
                cats[r, k] = c
        return out, cats.to(tokens.device)

    def start(self, obs: Observation, info: EnvInfo, sup: Supervision | None = None):
        if self.training and sup is None:
            raise ValueError("KIM-Net trains on labels from the gold path: rollout passes the supervision")
        tokens, cats = self.abstract_tokens(obs.instr, info.tokenizer)
        # Multi-word phrases leave PADs inside the sequence: move the real tokens to the front.
        keep = tokens != PAD_ID
        order = torch.argsort((~keep).to(torch.int8), dim=1, stable=True)
        tokens = tokens.gather(1, order)
        ctx, ctx_mask, h0, c0 = self.encoder(tokens, keep.sum(dim=1), self.drop)
        A, dev = len(tokens), tokens.device
        M = self.cfg.match_dim
        objects = (cats >= 0) & (cats < N_CLASSES)
        # Landmark ordinals: the object entities in order (rooms are skipped).
        ent = torch.full_like(cats, -1)
        for r in range(A):
            oc = cats[r][objects[r]]
            ent[r, :len(oc)] = oc
        landmarks = self._landmarks(sup, ent)
        state = {"h": h0, "c": c0,
                 "ctx": self.drop(ctx), "ctx_mask": ctx_mask, "entities": ent, "landmark_node": landmarks,
                 "pointer": torch.zeros(A, dtype=torch.long, device=dev),
                 "psi_h": torch.zeros(A, M, device=dev), "psi_c": torch.zeros(A, M, device=dev),
                 "phi_h": torch.zeros(A, M, device=dev), "phi_c": torch.zeros(A, M, device=dev),
                 "prev": torch.zeros(A, obs.cand.angles.shape[-1], device=dev),
                 "lm_node": obs.node.clone(), "branch": torch.full((A,), -1, dtype=torch.long, device=dev),
                 "exclude": torch.full((A,), -1, dtype=torch.long, device=dev),
                 "low": torch.zeros(A, dtype=torch.long, device=dev),
                 "backtracks": torch.zeros(A, dtype=torch.long, device=dev)}
        if self.training:
            state["pointer"] = self._skip_unseen(state["pointer"], ent, landmarks)
        state.update(self._gold(sup, A, dev))
        self._graph_positions = info.positions
        self._memory = info.max_steps + 1
        state.update(self._reset_memory(obs, torch.ones(A, dtype=torch.bool, device=dev), None))
        return state

    # -- labels from the gold path -------------------------------------------------------------

    def _landmarks(self, sup: Supervision | None, ent: torch.Tensor) -> torch.Tensor:
        """(A, MAX_ENTITIES) global node of each object entity's landmark on the gold path, -1
        where no gold-path viewpoint sees an object of its class (everywhere without the
        supervision: greedy evaluation reads no labels)."""
        out = np.full(ent.shape, -1, dtype=np.int64)
        if sup is None:
            return torch.from_numpy(out).to(ent.device)
        cls, dist = sup.data.objects["class"], sup.data.objects["geom"][..., -1]
        ent_np = ent.cpu().numpy()
        for r, path in enumerate(sup.gold_paths()):
            lo = 0
            for k in range(MAX_ENTITIES):
                c = ent_np[r, k]
                if c < 0:
                    break
                seen = cls[path[lo:]] == c                       # (P', 36, 8)
                d = np.where(seen, dist[path[lo:]], np.inf).reshape(len(path) - lo, -1).min(axis=1)
                if np.isfinite(d).any():
                    i = lo + int(d.argmin())
                    out[r, k] = path[i]
                    lo = i
        return torch.from_numpy(out).to(ent.device)

    @staticmethod
    def _skip_unseen(pointer: torch.Tensor, entities: torch.Tensor, landmark_node: torch.Tensor) -> torch.Tensor:
        """Training: pass over the entities the gold path never sees (they have no label).
        Inference cannot know them, so there the pointer moves on Psi_t alone."""
        ar = torch.arange(len(pointer), device=pointer.device)
        for _ in range(MAX_ENTITIES):
            k = pointer.clamp(max=MAX_ENTITIES - 1)
            unseen = (pointer < MAX_ENTITIES) & (entities[ar, k] >= 0) & (landmark_node[ar, k] < 0)
            if not unseen.any():
                break
            pointer = pointer + unseen.long()
        return pointer

    @staticmethod
    def _gold(sup: Supervision | None, rows: int, device) -> dict[str, torch.Tensor]:
        """The gold path's nodes per row, (A, P), -1 past its end (all -1 without the supervision)."""
        paths = sup.gold_paths() if sup is not None else [np.zeros(0, dtype=np.int64)] * rows
        P = max(1, max((len(p) for p in paths), default=1))
        nodes = np.full((len(paths), P), -1, dtype=np.int64)
        for r, p in enumerate(paths):
            nodes[r, :len(p)] = p
        return {"gold": torch.from_numpy(nodes).to(device)}

    def _reset_memory(self, obs: Observation, rows: torch.Tensor, state) -> dict:
        """Start the path memory again at the current viewpoint for ``rows`` (bool)."""
        pos = self._pos(obs)
        if state is None:
            mem = torch.zeros(len(rows), self._memory, 2, device=pos.device)
            n = torch.zeros(len(rows), dtype=torch.long, device=pos.device)
        else:
            mem, n = state["mem"].clone(), state["mem_len"].clone()
        mem[rows, 0] = pos[rows]
        n[rows] = 1
        return {"mem": mem, "mem_len": n}

    # -- one step ------------------------------------------------------------------------------

    def act(self, state, obs: Observation, mask, sup: Supervision | None = None):
        cfg = self.cfg
        A = len(obs)
        dev = obs.node.device
        ar = torch.arange(A, device=dev)
        # Path memory: append the current viewpoint where it changed.
        pos = self._pos(obs)
        mem, n = state["mem"].clone(), state["mem_len"].clone()
        moved = (mem[ar, (n - 1).clamp(min=0)] - pos).abs().sum(dim=1) > 1e-6
        grow = moved & (n < mem.shape[1])
        mem[ar[grow], n[grow]] = pos[grow]
        n = n + grow.long()
        # Vision-instruction matching: the next unmatched entity attends over the detections.
        pointer = state["pointer"].clamp(max=MAX_ENTITIES - 1)
        ent = state["entities"][ar, pointer]
        done_all = (state["pointer"] >= MAX_ENTITIES) | (ent < 0)
        ent_idx = torch.where(done_all, torch.full_like(ent, self.entity_embed.num_embeddings - 1), ent)
        q = self.entity_embed(ent_idx)
        # The level views' detections (12 x 8): the up / down rows add few landmarks and
        # triple the cost of the step.
        level = slice(12, 24)
        cls = obs.objects.cls[:, level].flatten(1)                                # (A, 96)
        geom = obs.objects.geom[:, level].flatten(1, 2).clone()
        geom[..., -1] = geom[..., -1] / 5.0
        ang = obs.view_angles[:, level, None].expand(-1, -1, obs.objects.cls.shape[2], -1).flatten(1, 2)
        det = self.detection(torch.cat([self.class_embed(cls + 1), geom, ang], dim=2))
        scores = torch.bmm(self.k_vis(det), self.q_vis(q)[:, :, None]).squeeze(2).masked_fill(cls < 0, float("-inf"))
        w = torch.softmax(scores, dim=1).nan_to_num(0.0)
        attended = torch.bmm(w[:, None], det).squeeze(1)
        psi_h, psi_c, ponder = self.psi_cell(torch.cat([self.q_vis(attended), q], dim=1),
                                             (state["psi_h"], state["psi_c"]))
        psi_logit = self.psi_out(psi_h).squeeze(1)
        psi = torch.sigmoid(psi_logit) * (~done_all)
        # Trajectory-instruction matching on the rasterised memory.
        img, _ = raster_paths(mem, n)
        phi_h, phi_c = self.phi_cell(self.cnn(img), (state["phi_h"], state["phi_c"]))
        instr = self.phi_att(phi_h, state["ctx"], state["ctx_mask"])
        phi_logit = self.phi_out(torch.cat([phi_h, instr], dim=1)).squeeze(1)
        phi = torch.sigmoid(phi_logit)
        # The follower, its candidate query gated by the matchers.
        pano = torch.cat([masked(obs.view_feats, mask, obs.rows), obs.view_angles], dim=2)
        cand = torch.cat([masked(obs.cand.feats, mask, obs.rows), obs.cand.angles], dim=2)
        cand = torch.cat([cand[:, :1] + self.stop_embedding, cand[:, 1:]], dim=1)
        h, c, h_tilde, attended_pano = self.decoder(state, pano, self.drop)
        gate = cfg.lam * psi[:, None] * self.c_vis(attended_pano) + phi[:, None] * self.c_traj(phi_h)
        query = self.query(torch.cat([self.drop(h_tilde), gate], dim=1))
        logits = self.candidate_att_layer.scores(query, cand)
        # After a backtrack the branch taken before is not chosen again.
        excluded = (obs.cand.node == state["exclude"][:, None]) & (obs.node == state["lm_node"])[:, None]
        logits = logits.masked_fill(excluded & (obs.cand.node >= 0), float("-inf"))

        new = {**state, "h": h, "c": c, "psi_h": psi_h, "psi_c": psi_c, "phi_h": phi_h, "phi_c": phi_c,
               "mem": mem, "mem_len": n, "cand_angles": obs.cand.angles, "cand_node": obs.cand.node,
               "psi": psi.detach(), "phi": phi.detach()}
        # Labels where the gold path defines them, and the pointer: the gold landmarks while
        # training, the agent's own Psi_t when not.
        at_landmark = (obs.node == state["landmark_node"][ar, pointer]) & ~done_all
        on_gold = (state["gold"] == obs.node[:, None]).any(dim=1)
        if self.training:
            target_track = self._on_track(state, obs, pointer).float()
            l_vis = F.binary_cross_entropy_with_logits(psi_logit, at_landmark.float(), reduction="none")
            l_track = F.binary_cross_entropy_with_logits(phi_logit, target_track, reduction="none")
            new["aux"] = (l_vis * on_gold).sum() + l_track.sum() + cfg.ponder_cost * ponder.sum()
            reached = at_landmark
        else:
            reached = (psi > 0.5) & ~done_all
        new["low"] = torch.where(phi < 0.5, state["low"] + 1, torch.zeros_like(state["low"]))
        if reached.any():
            new["pointer"] = state["pointer"] + reached.long()
            if self.training:
                new["pointer"] = self._skip_unseen(new["pointer"], state["entities"], state["landmark_node"])
            new["lm_node"] = torch.where(reached, obs.node, state["lm_node"])
            new["branch"] = torch.where(reached, torch.full_like(state["branch"], -1), state["branch"])
            new["exclude"] = torch.where(reached, torch.full_like(state["exclude"], -1), state["exclude"])
            new.update(self._reset_memory(obs, reached, new))
        return logits, torch.zeros(A, device=dev), new

    def _pos(self, obs: Observation) -> torch.Tensor:
        return torch.from_numpy(self._graph_positions[obs.node.cpu().numpy(), :2]).float().to(obs.node.device)

    def _on_track(self, state, obs: Observation, pointer: torch.Tensor) -> torch.Tensor:
        """Within 3 m of the gold path's nodes between the last landmark and the next (all of
        the path when the landmarks are unknown)."""
        gold = state["gold"]                                             # (A, P)
        A, P = gold.shape
        ar = torch.arange(A, device=gold.device)
        idx = torch.arange(P, device=gold.device)[None, :]
        def index_of(node):                                              # position of node on the gold path
            hit = gold == node[:, None]
            return torch.where(hit.any(dim=1), hit.float().argmax(dim=1), torch.full_like(node, -1))
        prev_lm = state["landmark_node"][ar, (pointer - 1).clamp(min=0)]
        lo = torch.where(pointer > 0, index_of(prev_lm), torch.zeros_like(pointer)).clamp(min=0)
        nxt = index_of(state["landmark_node"][ar, pointer])
        hi = torch.where(nxt >= 0, nxt, torch.full_like(nxt, P - 1))
        seg = (idx >= lo[:, None]) & (idx <= hi[:, None]) & (gold >= 0)
        pos = self._graph_positions
        gp = torch.from_numpy(pos[gold.clamp(min=0).cpu().numpy()]).float().to(gold.device)   # (A, P, 3)
        here = torch.from_numpy(pos[obs.node.cpu().numpy()]).float().to(gold.device)
        d = (gp - here[:, None]).norm(dim=2).masked_fill(~seg, float("inf")).min(dim=1).values
        return d < SUCCESS_M

    # -- backtracking --------------------------------------------------------------------------

    def remember(self, state, obs: Observation, action: torch.Tensor):
        ar = torch.arange(len(action), device=action.device)
        prev = state["cand_angles"][ar, action]
        leaving = (obs.node == state["lm_node"]) & (action != STOP)
        branch = torch.where(leaving, state["cand_node"][ar, action], state["branch"])
        return {**state, "prev": prev, "branch": branch}

    def select(self, state, keep: torch.Tensor):
        return {k: v[keep] for k, v in state.items() if k not in ("cand_angles", "cand_node")}

    def correct(self, state, obs: Observation, walk):
        """Self-correction (inference only): walk back to the last landmark after two steps off
        track, at most twice per episode, and exclude the branch taken from it."""
        if self.training or not self.cfg.self_correction:
            return state, obs
        back = (state["low"] >= 2) & (state["backtracks"] < 2) & (obs.node != state["lm_node"])
        if not back.any():
            return state, obs
        targets = torch.where(back, state["lm_node"], obs.node)
        obs = walk(targets.cpu().numpy())
        state = {**state, "exclude": torch.where(back, state["branch"], state["exclude"]),
                 "low": torch.where(back, torch.zeros_like(state["low"]), state["low"]),
                 "backtracks": state["backtracks"] + back.long()}
        state.update(self._reset_memory(obs, back, state))
        return state, obs
