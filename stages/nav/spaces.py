"""The three action spaces of the navigation environment (docs/validation.md section 2), each a
``NavEnv`` (``stages.nav.env``) of its own:

* ``PanoramicEnv`` (EnvDrop, VLN-BERT, KIM-Net): slot 0 of the candidates is STOP, slots 1..K the
  graph neighbours (view feature of the candidate file's ``view_index``); moving makes the agent
  face that view, as EnvDrop's ``make_equiv_action`` does. 15 decisions at most.
* ``LowLevelEnv`` (seeds 000 and 002): ``Low.LEFT/RIGHT`` turn 30 deg, ``UP/DOWN`` look 30 deg
  (clamped), ``FORWARD`` moves to the navigable neighbour nearest the view centre (no-op when
  none is in the field of view), ``BACKWARD`` (only with ``backward=True``) the same behind the
  agent, heading kept; ``STOP``. 40 actions at most.
* ``TopoEnv`` (seed 003): slot 0 is STOP, slots 1.. the nodes of the agent's topological map
  (visited viewpoints and the neighbours seen from them, in order of discovery); choosing one
  walks the shortest path over the map's edges to it, every edge counting in TL (DUET / ETP).
  15 decisions at most.

``make_env`` builds the one an agent's ``space`` names. Each space's ``teacher`` is its
shortest-path teacher; following it reproduces the gold path (see the docstrings).
"""
from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

import numpy as np

from schemas.views import N_VIEWS, STEP, angle_feature, turn
from stages.nav.env import STOP, MapView, NavEnv, NavEpisode, Observation, Space
from stages.nav.envdata import EnvData
from stages.nav.topomap import TopoMap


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


def view_block(view, radius: int = 1) -> np.ndarray:
    """(..., (2r+1)^2) view indices of the block around ``view``: headings h-r..h+r (wrapping),
    elevations e-r..e+r clamped to the three rows, row-major from the lowest elevation. With
    r = 1 it is the 90 x 90 deg neighbourhood seed 000 attends over (docs/validation.md 3.3)."""
    view = np.asarray(view, dtype=np.int64)
    off = np.arange(-radius, radius + 1)
    return turn(view[..., None, None], off[None, :], off[:, None]).reshape(*view.shape, -1)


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
LEVEL_VIEWS = ((1 << 12) - 1) << 12
"""Bit mask over the 36 views: the 12 level ones (12-23)."""


class PanoramicEnv(NavEnv):
    """Choose a neighbour (or STOP) among the candidates; KIM-Net may also ``walk`` back."""

    space = "panoramic"
    default_max_steps = 15  # VLN-BERT's ``maxAction`` (EnvDrop uses 35)

    def _move(self, rows, a) -> np.ndarray:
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

    def walk(self, targets) -> Observation:
        """Move each running episode along a shortest path to ``targets`` (global viewpoints,
        one per row), every edge recorded (it counts in TL), no decision used: KIM-Net's
        backtracking to its last landmark. Faces the last edge's view."""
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

    def _teach(self, rows: np.ndarray) -> np.ndarray:
        """STOP at a goal, else the candidate slot of the next viewpoint on a shortest path (so
        following it walks the gold path, a shortest path)."""
        at_goal, _ = self._at_goal(rows)
        k, finite = self._next_slot(rows)
        return np.where(at_goal | ~finite, STOP, k + 1)

    def _observe_space(self, obs, rows, node, heading) -> None:
        obs.cand = self._candidates(node, heading)


class LowLevelEnv(NavEnv):
    """Turn, look, move forward (and backward) and stop, as MatterSim's discrete actions."""

    space = "lowlevel"
    default_max_steps = 40

    def __init__(self, data: EnvData, max_steps: int | None = None, backward: bool = False, **kwargs):
        super().__init__(data, max_steps, **kwargs)
        self.backward = bool(backward)
        self._move_dist = data.move_distances(self.backward)

    def _move(self, rows, a) -> np.ndarray:
        invalid = (a < 0) | (a > _BACKWARD) | ((a == _BACKWARD) & (not self.backward))
        if invalid.any():
            bad = int(np.flatnonzero(invalid)[0])
            raise ValueError(f"row {bad}: action {a[bad]} is not a low-level action of this environment")
        v = self.view[rows]
        dh = np.where(a == _LEFT, -1, np.where(a == _RIGHT, 1, 0))
        de = np.where(a == _UP, 1, np.where(a == _DOWN, -1, 0))
        self.view[rows] = turn(v, dh, de)
        node = self.node[rows]
        target = np.where(a == _FORWARD, self.data.forward[node, v],
                          np.where(a == _BACKWARD, self.data.backward[node, v], -1))
        moved = target >= 0
        self.node[rows[moved]] = target[moved]
        self._record(rows[moved])
        return a == _STOP

    def _teach(self, rows: np.ndarray) -> np.ndarray:
        """The next viewpoint on a shortest path over the edges low-level moves can take (every
        edge on grid-like houses; on Matterport3D 4% of edges are never the nearest neighbour
        of any view, and the teacher walks round them); FORWARD (BACKWARD) when the current
        view reaches it, else turn (elevation first, then the shorter way) to the nearest view
        that does; at a goal, turn to a goal view (object goals) and STOP."""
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
        turn_ = TURN_FIRST[view, best]
        here = cost[A, best] == 0
        move = np.where((fwd >> view) & 1 == 1, _FORWARD, _BACKWARD)
        act = np.where(here, np.where(at_goal, _STOP, move), turn_)
        return np.where(at_goal | finite, act, _STOP).astype(np.int64)


class TopoEnv(NavEnv):
    """Choose a node of the agent's topological map (or STOP); the walk there is on the map."""

    space = "topo"
    default_max_steps = 15  # DUET's decisions

    def _start(self, batch: int) -> None:
        feat_dim = self.data.features.shape[-1] if self.data.features is not None else 0
        self._maps = [TopoMap(feat_dim) for _ in range(batch)]
        for b in range(batch):
            self._visit(b)

    def _move(self, rows, a) -> np.ndarray:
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

    def _teach(self, rows: np.ndarray) -> np.ndarray:
        """DUET's demonstrator: STOP at a goal, else the unvisited map node minimising
        d(current, n) + d(n, goal)."""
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

    def _observe_space(self, obs, rows, node, heading) -> None:
        obs.cand = self._candidates(node, heading)
        d = self.data
        g = self.graphs
        A = len(rows)
        M = max((len(self._maps[b]) for b in rows.tolist()), default=0)
        nodes = np.full((A, 1 + M), -1, dtype=np.int64)
        visited = np.zeros((A, 1 + M), dtype=bool)
        step = np.full((A, 1 + M), -1, dtype=np.int64)
        dist = np.zeros((A, 1 + M, 1 + M))
        current = np.zeros(A, dtype=np.int64)
        D = d.features.shape[-1] if d.features is not None else 0
        feats = np.zeros((A, 1 + M, D), dtype=np.float32)
        for r, b in enumerate(rows.tolist()):
            m = self._maps[b]
            n = len(m)
            nodes[r, 1:1 + n] = m.nodes
            visited[r, 1:1 + n] = m.visited
            step[r, 1:1 + n] = m.visit_step
            current[r] = m.slot[int(self.node[b])] + 1
            dist[r, 1:1 + n, 1:1 + n] = m.dist[:n, :n]
            if D:
                feats[r, 1:1 + n] = m.feats[:n]
        mask = nodes >= 0
        mask[:, 0] = True
        cur = self.node[rows]
        safe = np.where(nodes >= 0, nodes, cur[:, None])
        delta = g.positions[safe] - g.positions[cur][:, None, :]
        rel_h = np.arctan2(delta[..., 0], delta[..., 1]) - (self.view[rows] % 12)[:, None] * STEP
        rel_e = np.arctan2(delta[..., 2], np.hypot(delta[..., 0], delta[..., 1]))
        ang = angle_feature(rel_h, rel_e, self.tile) * (nodes >= 0)[..., None]
        obs.map = MapView(node=self._t(nodes), mask=self._t(mask), visited=self._t(visited), step=self._t(step),
                          angles=self._t(ang.astype(np.float32)), dist=self._t(dist), current=self._t(current),
                          feats=self._t(feats) if D else None)


ENVS: dict[str, type[NavEnv]] = {"panoramic": PanoramicEnv, "lowlevel": LowLevelEnv, "topo": TopoEnv}


def make_env(data: EnvData, space: Space = "panoramic", max_steps: int | None = None, backward: bool = False,
             **kwargs) -> NavEnv:
    """The environment of action space ``space`` (``backward``: the low-level space's BACKWARD);
    the other keyword arguments are ``NavEnv``'s."""
    if space not in ENVS:
        raise ValueError(f"unknown action space {space!r}; one of {', '.join(ENVS)}")
    if space == "lowlevel":
        return LowLevelEnv(data, max_steps, backward=backward, **kwargs)
    if backward:
        raise ValueError(f"backward=True is for the low-level action space, not {space!r}")
    return ENVS[space](data, max_steps, **kwargs)


def rollout_teacher(env: NavEnv, episodes: Sequence[NavEpisode]) -> list[dict]:
    """Run the teacher to the end on ``episodes``; returns the predictions (a gold-path check)."""
    obs = env.reset(episodes)
    while len(obs):
        obs = env.step(env.teacher())
    return env.predictions()
