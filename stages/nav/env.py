"""``GraphNavEnv``: batched navigation over the graphs of a dataset, with no simulator process.

State per episode: (house, viewpoint, view), the view ``12 * e + h`` being one of DESIGN.md's 36
(heading ``h * 30 deg``, elevation ``(e - 1) * 30 deg``). The start heading is the episode's,
snapped to the nearest 30 deg, elevation level, as MatterSim's discretised mode does.

Three action spaces (VALIDATION.md section 2):

* ``panoramic`` (EnvDrop, VLN-BERT, KIM-Net): slot 0 of the candidates is STOP, slots 1..K the
  graph neighbours (view feature of the candidate file's ``view_index``); moving makes the agent
  face that view, as EnvDrop's ``make_equiv_action`` does. 15 decisions at most.
* ``lowlevel`` (seeds 000 and 002): ``Low.LEFT/RIGHT`` turn 30 deg, ``UP/DOWN`` look 30 deg
  (clamped), ``FORWARD`` moves to the navigable neighbour nearest the view centre (no-op when
  none is in the field of view), ``BACKWARD`` (only with ``backward=True``) the same behind the
  agent, heading kept; ``STOP``. 40 actions at most.
* ``topo`` (seed 003): slot 0 is STOP, slots 1.. the nodes of the agent's topological map
  (visited viewpoints and the neighbours seen from them, in order of discovery); choosing one
  walks the shortest path over the map's edges to it, every edge counting in TL (DUET / ETP).
  15 decisions at most.

Every observation is a batch of torch tensors over the episodes still running: an episode
that stops (or runs out of steps) leaves the batch, and ``Observation.keep`` says which rows of
the previous observation remain, so that an agent drops the same rows of its hidden state
(``h = h[obs.keep]``). ``Observation.teacher`` is the shortest-path teacher's action for each
row, in the row's action space; following it reproduces the gold path (see ``teacher``).
``stop_on_success`` ends an episode as soon as it stands at a goal facing a goal view (the
"without DONE" diagnostic of SSR's Table 2). ``stopped`` says which episodes called STOP (or
were stopped so) rather than running out of steps. Trajectories are recorded as viewpoint
lists without repeats and come out in the R2R
leaderboard format (``predictions``) or as arrays for ``metrics.score_paths`` (``paths``).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
import torch

from schemas.r2r import R2REpisode
from stages.lib.text import PAD_ID, Tokenizer
from stages.nav.envdata import N_VIEWS, STEP, VIEW_ELEVATION, VIEW_HEADING, EnvData, angle_feature
from stages.nav.topomap import TopoMap

Space = Literal["panoramic", "lowlevel", "topo"]
STOP = 0
"""Slot 0 of the panoramic candidates and of the topological map is STOP."""
MAX_STEPS = {"panoramic": 15, "lowlevel": 40, "topo": 15}
"""VLN-BERT's ``maxAction`` 15 (EnvDrop uses 35), 40 low-level actions, DUET's 15 decisions."""


class Low(IntEnum):
    """Low-level actions (MatterSim semantics on the 36 discrete views)."""

    STOP = 0
    LEFT = 1
    RIGHT = 2
    UP = 3
    DOWN = 4
    FORWARD = 5
    BACKWARD = 6


# Plain ints of the actions for the array code (IntEnum attribute lookups are slow in loops).
_STOP, _LEFT, _RIGHT, _UP, _DOWN, _FORWARD, _BACKWARD = (int(a) for a in Low)


@dataclass(frozen=True)
class NavEpisode:
    """One instruction to follow: start = ``path[0]``, success at ``goals`` (default the path's
    end); ``goal_views`` (object goals) lists per goal the views that must be faced at STOP, and
    ``goal_class`` is the goal's mpcat40 index (-1 for instructions)."""

    instr_id: str
    scan: str
    path: tuple[str, ...]
    heading: float
    instruction: str = ""
    goals: tuple[str, ...] = ()
    goal_views: tuple[tuple[int, ...], ...] = ()
    goal_class: int = -1

    @property
    def goal_list(self) -> tuple[str, ...]:
        return self.goals or (self.path[-1],)


def r2r_episodes(episodes: Sequence[R2REpisode]) -> list[NavEpisode]:
    """One NavEpisode per instruction, ``instr_id`` = ``<path_id>_<k>`` as the leaderboard's."""
    return [NavEpisode(f"{e.path_id}_{k}", e.scan, tuple(e.path), float(e.heading), text)
            for e in episodes for k, text in enumerate(e.instructions)]


@dataclass
class Observation:
    """The episodes still running, one row each (tensors on the environment's device).

    Panoramic and topo spaces fill the ``cand_*`` fields (slot 0 STOP: zero feature, zero
    angle, ``cand_node`` -1); topo fills the ``map_*`` fields; ``depth`` and the ``obj_*``
    fields are there when the environment was built with them.
    """

    rows: torch.Tensor                  # (A,) index of each row's episode in the reset batch
    keep: torch.Tensor | None           # (A_prev,) bool: rows of the previous observation kept
    step: torch.Tensor                  # (A,) decisions / actions taken so far
    node: torch.Tensor                  # (A,) global viewpoint index
    view: torch.Tensor                  # (A,) current view 12 * e + h
    dist_to_goal: torch.Tensor          # (A,) shortest-path distance to the nearest goal (m)
    teacher: torch.Tensor               # (A,) the teacher's action in this space
    goal_class: torch.Tensor            # (A,) mpcat40 index of an object goal, -1 for instructions
    instr: torch.Tensor | None = None   # (A, L) token ids (speaker vocabulary), PAD_ID-padded
    instr_len: torch.Tensor | None = None
    view_feats: torch.Tensor | None = None   # (A, 36, D)
    view_angles: torch.Tensor | None = None  # (A, 36, 4 * tile) relative to the current heading
    depth: torch.Tensor | None = None        # (A, 36, 12)
    obj_class: torch.Tensor | None = None    # (A, 36, 8) mpcat40 index, -1 = empty slot
    obj_category: torch.Tensor | None = None  # (A, 36, 8) fine category index, -1 = empty
    obj_instance: torch.Tensor | None = None  # (A, 36, 8) instance id (houses/<scan>.json), 0 = empty
    obj_geom: torch.Tensor | None = None     # (A, 36, 8, 6) area, cx, cy, w, h (view coords), distance (m)
    cand_feats: torch.Tensor | None = None   # (A, 1 + K, D)
    cand_angles: torch.Tensor | None = None  # (A, 1 + K, 4 * tile)
    cand_mask: torch.Tensor | None = None    # (A, 1 + K) bool
    cand_node: torch.Tensor | None = None    # (A, 1 + K) global viewpoint, -1 for STOP / padding
    cand_view: torch.Tensor | None = None    # (A, 1 + K) view index of the candidate, 0 for STOP
    map_node: torch.Tensor | None = None     # (A, 1 + M) global viewpoint, -1 for STOP / padding
    map_mask: torch.Tensor | None = None     # (A, 1 + M) bool, STOP included
    map_visited: torch.Tensor | None = None  # (A, 1 + M) bool
    map_step: torch.Tensor | None = None     # (A, 1 + M) decision at which a node was visited, -1 if not
    map_feats: torch.Tensor | None = None    # (A, 1 + M, D) visited: mean of its 36 views; seen: mean of the views that saw it
    map_angles: torch.Tensor | None = None   # (A, 1 + M, 4 * tile) direction from the current node
    map_dist: torch.Tensor | None = None     # (A, 1 + M, 1 + M) shortest distances over the map's edges
    map_current: torch.Tensor | None = None  # (A,) slot of the current viewpoint

    def __len__(self) -> int:
        return len(self.rows)


def view_block(view, radius: int = 1) -> np.ndarray:
    """(..., (2r+1)^2) view indices of the block around ``view``: headings h-r..h+r (wrapping),
    elevations e-r..e+r clamped to the three rows, row-major from the lowest elevation. With
    r = 1 it is the 90 x 90 deg neighbourhood seed 000 attends over (VALIDATION.md 3.3)."""
    view = np.asarray(view, dtype=np.int64)
    off = np.arange(-radius, radius + 1)
    h = (view[..., None, None] % 12 + off[None, :]) % 12
    e = np.clip(view[..., None, None] // 12 + off[:, None], 0, 2)
    return (12 * e + h).reshape(*view.shape, -1)


def _turn_tables() -> tuple[np.ndarray, np.ndarray]:
    """(cost, first action) of getting from view a to view b by turning and looking: elevation
    first, then the shorter way round (right on a tie, as MatterSim's teacher)."""
    a = np.arange(N_VIEWS)[:, None]
    b = np.arange(N_VIEWS)[None, :]
    ha, ea, hb, eb = a % 12, a // 12, b % 12, b // 12
    right = (hb - ha) % 12
    left = (ha - hb) % 12
    cost = np.minimum(right, left) + np.abs(eb - ea)
    first = np.where(eb > ea, Low.UP, np.where(eb < ea, Low.DOWN,
                     np.where(right == 0, Low.STOP, np.where(right <= left, Low.RIGHT, Low.LEFT))))
    return cost.astype(np.float64), first.astype(np.int64)


TURN_COST, TURN_FIRST = _turn_tables()
ALL_VIEWS = (1 << N_VIEWS) - 1
LEVEL_VIEWS = ((1 << 12) - 1) << 12
"""Bit masks over the 36 views: all of them, and the 12 level ones (12-23)."""


class GraphNavEnv:
    """A batch of episodes navigating ``data``'s houses in one action space."""

    def __init__(self, data: EnvData, space: Space = "panoramic", max_steps: int | None = None,
                 backward: bool = False, angle_tile: int = 8, tokenizer: Tokenizer | None = None,
                 max_instr_len: int = 80, depth: bool = False, objects: bool = False, device: str = "cpu",
                 stop_on_success: bool = False):
        if space not in MAX_STEPS:
            raise ValueError(f"unknown action space {space!r}; one of {', '.join(MAX_STEPS)}")
        if depth and data.depth is None:
            raise ValueError("depth statistics were not loaded (EnvData.from_dataset(..., views=...))")
        if objects and data.objects is None:
            raise ValueError("object detections were not loaded (EnvData.from_dataset(..., views=...))")
        self.data = data
        self.graphs = data.graphs
        self.space = space
        self.max_steps = MAX_STEPS[space] if max_steps is None else int(max_steps)
        self.backward = bool(backward)
        self.tile = int(angle_tile)
        self.tokenizer = tokenizer
        self.max_instr_len = max_instr_len
        self.use_depth = depth
        self.use_objects = objects
        self.stop_on_success = bool(stop_on_success)
        self.device = torch.device(device)
        # Angles of the 36 views relative to each of the 12 headings: (12, 36, 4 * tile).
        rel = VIEW_HEADING[None, :] - np.arange(12)[:, None] * STEP
        self._view_angles = angle_feature(rel, np.broadcast_to(VIEW_ELEVATION, rel.shape), self.tile)
        self._move_dist = data.move_distances(self.backward) if space == "lowlevel" else None
        self._token_cache: dict[str, list[int]] = {}
        self.episodes: list[NavEpisode] = []

    # -- episodes ------------------------------------------------------------------------------

    def reset(self, episodes: Sequence[NavEpisode]) -> Observation:
        g = self.graphs
        self.episodes = list(episodes)
        B = len(self.episodes)
        self.node = np.empty(B, dtype=np.int64)
        goals = [[g.node(e.scan, v) for v in e.goal_list] for e in self.episodes]
        G = max((len(x) for x in goals), default=1)
        self.goals = np.full((B, G), -1, dtype=np.int64)
        self.goal_bits = np.zeros((B, G), dtype=np.int64)
        for b, e in enumerate(self.episodes):
            self.node[b] = g.node(e.scan, e.path[0])
            self.goals[b, :len(goals[b])] = goals[b]
            if e.goal_views:
                if len(e.goal_views) != len(goals[b]):
                    raise ValueError(f"{e.instr_id}: {len(e.goal_views)} goal view lists for {len(goals[b])} goals")
                self.goal_bits[b, :len(goals[b])] = [sum(1 << v for v in vs) for vs in e.goal_views]
            else:
                self.goal_bits[b, :len(goals[b])] = ALL_VIEWS
        heading = np.array([e.heading for e in self.episodes], dtype=np.float64)
        self.view = 12 + np.rint((heading % (2 * math.pi)) / STEP).astype(np.int64) % 12
        self.goal_class = np.array([e.goal_class for e in self.episodes], dtype=np.int64)
        self.steps = np.zeros(B, dtype=np.int64)
        self.active = np.ones(B, dtype=bool)
        self.stopped = np.zeros(B, dtype=bool)
        # Trajectories: (B, capacity) nodes and views, grown by doubling (topo steps walk paths).
        self._tn = np.zeros((B, self.max_steps + 2), dtype=np.int64)
        self._tv = np.zeros((B, self.max_steps + 2), dtype=np.int64)
        self._tn[:, 0], self._tv[:, 0] = self.node, self.view
        self._tl = np.ones(B, dtype=np.int64)
        self._rows = np.arange(B)
        self._tokens = self._tokenize() if self.tokenizer is not None else None
        if self.space == "topo":
            feat_dim = self.data.features.shape[-1] if self.data.features is not None else 0
            self._maps = [TopoMap(feat_dim) for _ in range(B)]
            for b in range(B):
                self._visit(b)
        return self._observe(keep=None)

    def _tokenize(self) -> tuple[np.ndarray, np.ndarray]:
        seqs = []
        for e in self.episodes:
            ids = self._token_cache.get(e.instruction)
            if ids is None:
                ids = self._token_cache[e.instruction] = self.tokenizer.encode(e.instruction, self.max_instr_len)
            seqs.append(ids)
        lengths = np.array([len(s) for s in seqs], dtype=np.int64)
        out = np.full((len(seqs), int(lengths.max(initial=1))), PAD_ID, dtype=np.int64)
        for b, s in enumerate(seqs):
            out[b, :len(s)] = s
        return out, lengths

    @property
    def done(self) -> bool:
        return not self.active.any()

    # -- stepping ------------------------------------------------------------------------------

    def step(self, actions) -> Observation:
        """Apply one action per row of the last observation; returns the next observation."""
        rows = self._rows
        a = np.asarray(actions.detach().cpu() if isinstance(actions, torch.Tensor) else actions, dtype=np.int64)
        if a.shape != rows.shape:
            raise ValueError(f"{a.shape[0] if a.ndim else 'a scalar'} actions for {len(rows)} rows")
        if self.space == "panoramic":
            stop = self._step_panoramic(rows, a)
        elif self.space == "lowlevel":
            stop = self._step_lowlevel(rows, a)
        else:
            stop = self._step_topo(rows, a)
        self.steps[rows] += 1
        if self.stop_on_success:
            stop = stop | self.success(rows)
        self.stopped[rows[stop]] = True
        ended = stop | (self.steps[rows] >= self.max_steps)
        self.active[rows[ended]] = False
        keep = ~ended
        self._rows = rows[keep]
        return self._observe(keep=keep)

    def _record(self, rows: np.ndarray) -> None:
        """Append each row's viewpoint (and view) to its trajectory where it changed."""
        rows = rows[self.node[rows] != self._tn[rows, self._tl[rows] - 1]]
        if not len(rows):
            return
        if int(self._tl[rows].max()) >= self._tn.shape[1]:
            grow = np.zeros_like(self._tn)
            self._tn, self._tv = np.hstack([self._tn, grow]), np.hstack([self._tv, grow])
        self._tn[rows, self._tl[rows]] = self.node[rows]
        self._tv[rows, self._tl[rows]] = self.view[rows]
        self._tl[rows] += 1

    def walk(self, targets) -> Observation:
        """Panoramic space: move each running episode along a shortest path to ``targets``
        (global viewpoints, one per row), every edge recorded (it counts in TL), no decision
        used: KIM-Net's backtracking to its last landmark. Faces the last edge's view."""
        if self.space != "panoramic":
            raise ValueError("walk() is for the panoramic action space")
        rows = self._rows
        targets = np.asarray(targets, dtype=np.int64)
        if targets.shape != rows.shape:
            raise ValueError(f"{targets.shape} targets for {len(rows)} rows")
        if (self.graphs.node_scan[targets] != self.graphs.node_scan[self.node[rows]]).any():
            raise ValueError("a target is in another house")
        while True:
            here = self.node[rows]
            going = rows[here != targets]
            if not len(going):
                break
            goal = targets[here != targets]
            nxt = self.graphs.next_hop(self.node[going], goal)
            if (nxt == self.node[going]).any():
                raise ValueError("a target cannot be reached from its episode's viewpoint")
            for b, n in zip(going.tolist(), nxt.tolist()):
                self.view[b] = self._view_towards(int(self.node[b]), n, self.view[b])
            self.node[going] = nxt
            self._record(going)
        return self._observe(keep=np.ones(len(rows), dtype=bool))

    def _append(self, b: int) -> None:
        """Append one episode's viewpoint to its trajectory (the topo walk, node by node)."""
        k = int(self._tl[b])
        if k >= self._tn.shape[1]:
            grow = np.zeros_like(self._tn)
            self._tn, self._tv = np.hstack([self._tn, grow]), np.hstack([self._tv, grow])
        self._tn[b, k], self._tv[b, k] = self.node[b], self.view[b]
        self._tl[b] = k + 1

    def _step_panoramic(self, rows, a) -> np.ndarray:
        d = self.data
        node = self.node[rows]
        count = d.cand_count[node]
        if ((a < 0) | (a > count)).any():
            bad = int(np.flatnonzero((a < 0) | (a > count))[0])
            raise ValueError(f"row {bad}: action {a[bad]} but only {count[bad]} candidates (slot 0 is STOP)")
        stop = a == STOP
        move = rows[~stop]
        k = a[~stop] - 1
        src = self.node[move]
        self.node[move] = d.cand_node[src, k]
        self.view[move] = d.cand_view[src, k]
        self._record(move)
        return stop

    def _step_lowlevel(self, rows, a) -> np.ndarray:
        invalid = (a < 0) | (a > _BACKWARD) | ((a == _BACKWARD) & (not self.backward))
        if invalid.any():
            bad = int(np.flatnonzero(invalid)[0])
            raise ValueError(f"row {bad}: action {a[bad]} is not a low-level action of this environment")
        v = self.view[rows]
        h, e = v % 12, v // 12
        h = np.where(a == _LEFT, (h - 1) % 12, np.where(a == _RIGHT, (h + 1) % 12, h))
        e = np.where(a == _UP, np.minimum(e + 1, 2), np.where(a == _DOWN, np.maximum(e - 1, 0), e))
        self.view[rows] = 12 * e + h
        node = self.node[rows]
        target = np.where(a == _FORWARD, self.data.forward[node, v],
                          np.where(a == _BACKWARD, self.data.backward[node, v], -1))
        moved = target >= 0
        self.node[rows[moved]] = target[moved]
        self._record(rows[moved])
        return a == _STOP

    def _step_topo(self, rows, a) -> np.ndarray:
        stop = a == STOP
        for r, b in enumerate(rows.tolist()):
            if stop[r]:
                continue
            m = self._maps[b]
            j = int(a[r]) - 1
            if not 0 <= j < len(m):
                raise ValueError(f"row {r}: action {a[r]} but the map has {len(m)} nodes (slot 0 is STOP)")
            cur = m.slot[int(self.node[b])]
            if j == cur:
                continue
            walk = m.path(cur, j)
            for s in walk[1:]:
                prev = int(self.node[b])
                self.node[b] = m.nodes[s]
                self.view[b] = self._view_towards(prev, m.nodes[s], self.view[b])
                self._append(b)
            self._visit(b, step=int(self.steps[b]) + 1)
        return stop

    def _view_towards(self, src: int, dst: int, default: int) -> int:
        """The candidate view of ``dst`` from ``src`` (the view the agent faces on arriving)."""
        row = self.data.cand_node[src].tolist()
        return int(self.data.cand_view[src, row.index(dst)]) if dst in row else int(default)

    def _visit(self, b: int, step: int = 0) -> None:
        """Mark episode b's current viewpoint visited and add its neighbours to the map."""
        d = self.data
        m = self._maps[b]
        node = int(self.node[b])
        s = m.add(node)
        if m.visited[s]:
            return
        m.visited[s] = True
        m.visit_step[s] = step
        k = int(d.cand_count[node])
        nbrs = d.cand_node[node, :k]
        slots = [m.add(int(n)) for n in nbrs.tolist()]
        m.connect_star(s, slots, self.graphs.dist(np.full(k, node), nbrs))
        if d.features is not None:
            m.feats[s] = d.features[node].astype(np.float32).mean(axis=0)
            for t, f in zip(slots, d.features[node, d.cand_view[node, :k]].astype(np.float32)):
                if not m.visited[t]:
                    # A seen node's feature: the mean of the views it was seen in.
                    m.seen_count[t] += 1
                    m.feats[t] += (f - m.feats[t]) / m.seen_count[t]

    # -- teachers ------------------------------------------------------------------------------

    def goal_distance(self, rows: np.ndarray) -> np.ndarray:
        """Shortest-path distance (m) from where episodes ``rows`` stand now to their nearest goal."""
        rows = np.asarray(rows, dtype=np.int64)
        return self._goal_dist(self.node[rows], rows)

    def _goal_dist(self, nodes: np.ndarray, rows: np.ndarray, flat: np.ndarray | None = None) -> np.ndarray:
        """min over each row's goals of d(nodes, goal); ``nodes`` is (A,) or (A, K)."""
        g = self.graphs
        goals = self.goals[rows]  # (A, G)
        flat = g.dist_flat if flat is None else flat
        n = nodes[..., None]
        gg = goals.reshape(goals.shape[0], *([1] * (nodes.ndim - 1)), goals.shape[1])
        d = flat[g.row_base[n] + g.local[np.maximum(gg, 0)]]
        return np.where(gg >= 0, d, np.inf).min(axis=-1)

    def success(self, rows: np.ndarray) -> np.ndarray:
        """Whether episodes ``rows`` stand at a goal facing one of its goal views (any view
        for episodes without goal views): SSR's success at DONE."""
        rows = np.asarray(rows, dtype=np.int64)
        at_goal, bits = self._at_goal(rows)
        return at_goal & (((bits >> self.view[rows]) & 1) == 1)

    def _at_goal(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(at a goal viewpoint, the goal views bitmask there) per row."""
        hit = self.goals[rows] == self.node[rows][:, None]
        bits = np.where(hit, self.goal_bits[rows], 0)
        return hit.any(axis=1), np.bitwise_or.reduce(bits, axis=1)

    def _next_slot(self, rows: np.ndarray, flat: np.ndarray | None = None,
                   usable: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(candidate index k, finite) of the neighbour on a shortest path to the nearest goal:
        argmin over candidates of w(node, n) + min_goal d(n, goal); the first on ties."""
        d = self.data
        node = self.node[rows]
        nbr = d.cand_node[node]  # (A, K)
        valid = nbr >= 0 if usable is None else usable
        safe = np.where(nbr >= 0, nbr, node[:, None])
        total = self.graphs.dist(node[:, None], safe) + self._goal_dist(safe, rows, flat)
        total = np.where(valid, total, np.inf)
        k = total.argmin(axis=1) if total.shape[1] else np.zeros(len(rows), dtype=np.int64)
        finite = np.isfinite(total[np.arange(len(rows)), k]) if total.shape[1] else np.zeros(len(rows), bool)
        return k, finite

    def teacher(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The shortest-path teacher's action for each running episode (or ``rows``).

        panoramic: STOP at a goal, else the candidate slot of the next viewpoint on a shortest
        path (so following it walks the gold path, a shortest path).
        lowlevel: next viewpoint on a shortest path over the edges low-level moves can take
        (every edge on grid-like houses; on Matterport3D 4% of edges are never the nearest
        neighbour of any view, and the teacher walks round them); FORWARD (BACKWARD) when
        the current view reaches it, else turn (elevation first, then the shorter way) to the
        nearest view that does; at a goal, turn to a goal view (object goals) and STOP.
        topo: DUET's demonstrator: STOP at a goal, else the unvisited map node minimising
        d(current, n) + d(n, goal).
        """
        rows = self._rows if rows is None else rows
        if not len(rows):
            return np.zeros(0, dtype=np.int64)
        if self.space == "panoramic":
            at_goal, _ = self._at_goal(rows)
            k, finite = self._next_slot(rows)
            return np.where(at_goal | ~finite, STOP, k + 1)
        if self.space == "lowlevel":
            return self._teacher_lowlevel(rows)
        return self._teacher_topo(rows)

    def _teacher_lowlevel(self, rows: np.ndarray) -> np.ndarray:
        d = self.data
        node, view = self.node[rows], self.view[rows]
        A = np.arange(len(rows))
        bits = d.forward_bits[node] | (d.backward_bits[node] if self.backward else 0)
        k, finite = self._next_slot(rows, self._move_dist, usable=(d.cand_node[node] >= 0) & (bits != 0))
        fwd = d.forward_bits[node, k] if d.kmax else np.zeros(len(rows), dtype=np.int64)
        bwd = d.backward_bits[node, k] if (self.backward and d.kmax) else np.zeros(len(rows), dtype=np.int64)
        at_goal, goal_bits = self._at_goal(rows)
        # Move now if the current view reaches the next viewpoint; else turn to the nearest view
        # that does, levelling the camera first (as Matterport3DSimulator's R2R teacher).
        reach = fwd | bwd
        level = reach & LEVEL_VIEWS
        reach = np.where((((reach >> view) & 1) == 1) | (level == 0), reach, level)
        target = np.where(at_goal, goal_bits, reach)
        mask = ((target[:, None] >> np.arange(N_VIEWS)) & 1).astype(bool)
        cost = np.where(mask, TURN_COST[view], np.inf)
        best = cost.argmin(axis=1)
        turn = TURN_FIRST[view, best]
        here = cost[A, best] == 0
        move = np.where((fwd >> view) & 1 == 1, _FORWARD, _BACKWARD)
        act = np.where(here, np.where(at_goal, _STOP, move), turn)
        return np.where(at_goal | finite, act, _STOP).astype(np.int64)

    def _teacher_topo(self, rows: np.ndarray) -> np.ndarray:
        out = np.zeros(len(rows), dtype=np.int64)
        at_goal, _ = self._at_goal(rows)
        for r, b in enumerate(rows.tolist()):
            if at_goal[r]:
                continue
            m = self._maps[b]
            cand = np.array([n for n, v in zip(m.nodes, m.visited) if not v], dtype=np.int64)
            if not len(cand):
                continue
            cost = self.graphs.dist(self.node[b], cand) + self._goal_dist(cand[None, :], np.array([b]))[0]
            out[r] = m.slot[int(cand[int(cost.argmin())])] + 1
        return out

    # -- observations --------------------------------------------------------------------------

    def _t(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x)).to(self.device)

    def _observe(self, keep: np.ndarray | None) -> Observation:
        d = self.data
        rows = self._rows
        node, view = self.node[rows], self.view[rows]
        heading = view % 12
        obs = Observation(rows=self._t(rows), keep=None if keep is None else self._t(keep),
                          step=self._t(self.steps[rows]), node=self._t(node), view=self._t(view),
                          dist_to_goal=self._t(self._goal_dist(node, rows)), teacher=self._t(self.teacher(rows)),
                          goal_class=self._t(self.goal_class[rows]))
        if self._tokens is not None:
            tokens, lengths = self._tokens
            obs.instr = self._t(tokens[rows])
            obs.instr_len = self._t(lengths[rows])
        if d.features is not None:
            obs.view_feats = self._t(d.features[node])
        obs.view_angles = self._t(self._view_angles[heading])
        if self.use_depth:
            obs.depth = self._t(d.depth[node])
        if self.use_objects:
            obs.obj_class = self._t(d.objects["class"][node].astype(np.int64))
            obs.obj_category = self._t(d.objects["category"][node].astype(np.int64))
            obs.obj_instance = self._t(d.objects["instance"][node].astype(np.int64))
            obs.obj_geom = self._t(d.objects["geom"][node])
        if self.space in ("panoramic", "topo"):
            self._observe_candidates(obs, node, heading)
        if self.space == "topo":
            self._observe_map(obs, rows)
        return obs

    def _observe_candidates(self, obs: Observation, node: np.ndarray, heading: np.ndarray) -> None:
        d = self.data
        K1 = 1 + int(d.cand_count[node].max(initial=0))
        valid = d.slot_valid[node, :K1]
        rel = d.slot_heading[node, :K1] - heading[:, None] * STEP
        obs.cand_angles = self._t(angle_feature(rel, d.slot_elevation[node, :K1], self.tile) * valid[..., None])
        obs.cand_mask = self._t(d.slot_mask[node, :K1])
        obs.cand_node = self._t(d.slot_node[node, :K1])
        obs.cand_view = self._t(d.slot_view[node, :K1])
        if d.feature_rows is not None:
            obs.cand_feats = self._t(d.feature_rows[d.slot_row[node, :K1]])

    def _observe_map(self, obs: Observation, rows: np.ndarray) -> None:
        d = self.data
        g = self.graphs
        A = len(rows)
        M = max((len(self._maps[b]) for b in rows.tolist()), default=0)
        node = np.full((A, 1 + M), -1, dtype=np.int64)
        visited = np.zeros((A, 1 + M), dtype=bool)
        step = np.full((A, 1 + M), -1, dtype=np.int64)
        dist = np.zeros((A, 1 + M, 1 + M))
        current = np.zeros(A, dtype=np.int64)
        D = d.features.shape[-1] if d.features is not None else 0
        feats = np.zeros((A, 1 + M, D), dtype=np.float32)
        for r, b in enumerate(rows.tolist()):
            m = self._maps[b]
            n = len(m)
            node[r, 1:1 + n] = m.nodes
            visited[r, 1:1 + n] = m.visited
            step[r, 1:1 + n] = m.visit_step
            current[r] = m.slot[int(self.node[b])] + 1
            dist[r, 1:1 + n, 1:1 + n] = m.dist[:n, :n]
            if D:
                feats[r, 1:1 + n] = m.feats[:n]
        mask = node >= 0
        mask[:, 0] = True
        cur = self.node[rows]
        safe = np.where(node >= 0, node, cur[:, None])
        delta = g.positions[safe] - g.positions[cur][:, None, :]
        rel_h = np.arctan2(delta[..., 0], delta[..., 1]) - (self.view[rows] % 12)[:, None] * STEP
        rel_e = np.arctan2(delta[..., 2], np.hypot(delta[..., 0], delta[..., 1]))
        ang = angle_feature(rel_h, rel_e, self.tile) * (node >= 0)[..., None]
        obs.map_node, obs.map_mask, obs.map_visited = self._t(node), self._t(mask), self._t(visited)
        obs.map_step, obs.map_dist, obs.map_current = self._t(step), self._t(dist), self._t(current)
        obs.map_angles = self._t(ang.astype(np.float32))
        if D:
            obs.map_feats = self._t(feats)

    # -- results -------------------------------------------------------------------------------

    def trajectories(self) -> list[list[str]]:
        """Each reset episode's viewpoints so far, without repeats."""
        ids = self.graphs.vp_ids
        return [[ids[n] for n in self._tn[b, :k]] for b, k in enumerate(self._tl.tolist())]

    def paths(self) -> tuple[np.ndarray, np.ndarray]:
        """(flat global nodes, lengths) of every reset episode's trajectory, for ``score_paths``."""
        lengths = self._tl.copy()
        keep = np.arange(self._tn.shape[1])[None, :] < lengths[:, None]
        return self._tn[keep], lengths

    def final_views(self) -> np.ndarray:
        """(B,) the view each episode faces now (at STOP, for object-goal visibility)."""
        return self.view.copy()

    def predictions(self) -> list[dict]:
        """R2R leaderboard records: ``[vp, heading, elevation]`` per viewpoint reached."""
        ids = self.graphs.vp_ids
        out = []
        for b, e in enumerate(self.episodes):
            k = int(self._tl[b])
            nodes, views = self._tn[b, :k].tolist(), self._tv[b, :k].tolist()
            out.append({"instr_id": e.instr_id,
                        "trajectory": [[ids[n], float(VIEW_HEADING[v]), float(VIEW_ELEVATION[v])]
                                       for n, v in zip(nodes, views)]})
        return out


def rollout_teacher(env: GraphNavEnv, episodes: Sequence[NavEpisode]) -> list[dict]:
    """Run the teacher to the end on ``episodes``; returns the predictions (a gold-path check)."""
    obs = env.reset(episodes)
    while len(obs):
        obs = env.step(obs.teacher)
    return env.predictions()
