"""The navigation environment's core: batched episodes over the graphs of a dataset, with no
simulator process. The three action spaces are its subclasses (``stages.nav.spaces``).

State per episode: (house, viewpoint, view), the view ``12 * e + h`` being one of the 36 of
``schemas.views`` (heading ``h * 30 deg``, elevation ``(e - 1) * 30 deg``). The start heading is
the episode's, snapped to the nearest 30 deg, elevation level, as MatterSim's discretised mode
does.

Every observation is a batch of torch tensors over the episodes still running: an episode
that stops (or runs out of steps) leaves the batch, and ``Observation.keep`` says which rows of
the previous observation remain, so that an agent drops the same rows of its hidden state
(``h = h[obs.keep]``). An agent sees observations and ``EnvInfo`` only. What training may read
besides (the shortest-path teacher's action, the distance to the goal, the gold path) is the
environment's ``Supervision``, which ``rollout`` hands to the policy only when it trains.
``stop_on_success`` ends an episode as soon as it stands at a goal facing a goal view (the
"without DONE" diagnostic of SSR's Table 2). ``stopped`` says which episodes called STOP (or
were stopped so) rather than running out of steps. Trajectories are recorded as viewpoint
lists without repeats and come out in the R2R leaderboard format (``predictions``) or as
arrays for ``metrics.score_paths`` (``paths``).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
import torch

from schemas.r2r import R2REpisode
from schemas.views import N_VIEWS, VIEW_ELEVATION, VIEW_HEADING, STEP, angle_feature, view_index
from stages.lib.text import PAD_ID, Tokenizer
from stages.nav.envdata import EnvData

Space = Literal["panoramic", "lowlevel", "topo"]
STOP = 0
"""Slot 0 of the panoramic candidates and of the topological map, and ``Low.STOP``, is STOP."""
ALL_VIEWS = (1 << N_VIEWS) - 1
"""Bit mask over the 36 views: all of them (a goal without goal views)."""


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
class Candidates:
    """The panoramic choices of each row (panoramic and topo spaces): slot 0 is STOP (zero
    feature, zero angle, node -1), slots 1..K the graph neighbours."""

    angles: torch.Tensor                 # (A, 1 + K, 4 * tile) relative to the current heading
    mask: torch.Tensor                   # (A, 1 + K) bool
    node: torch.Tensor                   # (A, 1 + K) global viewpoint, -1 for STOP / padding
    view: torch.Tensor                   # (A, 1 + K) view index of the candidate, 0 for STOP
    feats: torch.Tensor | None = None    # (A, 1 + K, D), when features were loaded


@dataclass
class MapView:
    """The topological map of each row (topo space): slot 0 is STOP, slots 1.. its nodes."""

    node: torch.Tensor                   # (A, 1 + M) global viewpoint, -1 for STOP / padding
    mask: torch.Tensor                   # (A, 1 + M) bool, STOP included
    visited: torch.Tensor                # (A, 1 + M) bool
    step: torch.Tensor                   # (A, 1 + M) decision at which a node was visited, -1 if not
    angles: torch.Tensor                 # (A, 1 + M, 4 * tile) direction from the current node
    dist: torch.Tensor                   # (A, 1 + M, 1 + M) shortest distances over the map's edges
    current: torch.Tensor                # (A,) slot of the current viewpoint
    feats: torch.Tensor | None = None    # (A, 1 + M, D) visited: mean of its 36 views; seen: mean of the views that saw it


@dataclass
class Detections:
    """The object detections of each row's 36 views (``stages.nav.viewstats``), 8 slots a view."""

    cls: torch.Tensor                    # (A, 36, 8) mpcat40 index, -1 = empty slot
    category: torch.Tensor               # (A, 36, 8) fine category index, -1 = empty
    instance: torch.Tensor               # (A, 36, 8) instance id (houses/<scan>.json), 0 = empty
    geom: torch.Tensor                   # (A, 36, 8, 6) area, cx, cy, w, h (view coords), distance (m)


@dataclass
class Observation:
    """The episodes still running, one row each (tensors on the environment's device). The
    optional parts are there when the environment gives them: ``instr`` with a tokenizer,
    ``view_feats`` with features, ``depth`` and ``objects`` when built with them, ``cand`` in the
    panoramic and topo spaces, ``map`` in the topo space."""

    rows: torch.Tensor                  # (A,) index of each row's episode in the reset batch
    keep: torch.Tensor | None           # (A_prev,) bool: rows of the previous observation kept
    step: torch.Tensor                  # (A,) decisions / actions taken so far
    node: torch.Tensor                  # (A,) global viewpoint index
    view: torch.Tensor                  # (A,) current view 12 * e + h
    goal_class: torch.Tensor            # (A,) mpcat40 index of an object goal, -1 for instructions
    view_angles: torch.Tensor           # (A, 36, 4 * tile) relative to the current heading
    instr: torch.Tensor | None = None   # (A, L) token ids (speaker vocabulary), PAD_ID-padded
    instr_len: torch.Tensor | None = None
    view_feats: torch.Tensor | None = None   # (A, 36, D)
    depth: torch.Tensor | None = None        # (A, 36, 12)
    objects: Detections | None = None
    cand: Candidates | None = None
    map: MapView | None = None

    def __len__(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class EnvInfo:
    """What an agent may know of its environment besides the observations, fixed for a run."""

    space: Space
    max_steps: int
    kmax: int                           # the most neighbours a viewpoint has
    tokenizer: Tokenizer | None
    positions: np.ndarray               # (N, 3) viewpoint positions: odometry (KIM-Net's path memory)


class Supervision:
    """What training may read about the running episodes and an agent must not see at test time:
    the shortest-path teacher's action, the distance to the nearest goal and the gold path, for
    the rows of the environment's last observation."""

    def __init__(self, env: "NavEnv"):
        self._env = env

    @property
    def data(self) -> EnvData:
        """The houses' tables (labels such as KIM-Net's landmarks are read from them)."""
        return self._env.data

    def teacher(self) -> torch.Tensor:
        """(A,) the teacher's action in the environment's space (see ``NavEnv.teacher``)."""
        return self._env._t(self._env.teacher())

    def dist_to_goal(self) -> torch.Tensor:
        """(A,) float64 shortest-path distance (m) to the nearest goal."""
        env = self._env
        return env._t(env.goal_distance(env._rows))

    def gold_paths(self) -> list[np.ndarray]:
        """Per row, the global viewpoints of its episode's reference path."""
        env = self._env
        g = env.graphs
        return [np.array([g.node(env.episodes[b].scan, v) for v in env.episodes[b].path])
                for b in env._rows.tolist()]


class NavEnv:
    """A batch of episodes navigating ``data``'s houses; a subclass is one action space: it
    moves (``_move``), teaches (``teacher``) and adds its part of the observation
    (``_observe_space``)."""

    space: ClassVar[Space]
    default_max_steps: ClassVar[int]

    def __init__(self, data: EnvData, max_steps: int | None = None, angle_tile: int = 8,
                 tokenizer: Tokenizer | None = None, max_instr_len: int = 80, depth: bool = False,
                 objects: bool = False, device: str = "cpu", stop_on_success: bool = False):
        if depth and data.depth is None:
            raise ValueError("depth statistics were not loaded (EnvData.from_dataset(..., views=...))")
        if objects and data.objects is None:
            raise ValueError("object detections were not loaded (EnvData.from_dataset(..., views=...))")
        self.data = data
        self.graphs = data.graphs
        self.max_steps = self.default_max_steps if max_steps is None else int(max_steps)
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
        self._token_cache: dict[str, list[int]] = {}
        self.episodes: list[NavEpisode] = []

    @property
    def info(self) -> EnvInfo:
        return EnvInfo(self.space, self.max_steps, self.data.kmax, self.tokenizer, self.graphs.positions)

    def supervision(self) -> Supervision:
        return Supervision(self)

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
        self.view = view_index(heading)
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
        self._start(B)
        return self._observe(keep=None)

    def _start(self, batch: int) -> None:
        """A space's own state for a freshly reset batch (the topo space's maps)."""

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
        stop = self._move(rows, a)
        self.steps[rows] += 1
        if self.stop_on_success:
            stop = stop | self.success(rows)
        self.stopped[rows[stop]] = True
        ended = stop | (self.steps[rows] >= self.max_steps)
        self.active[rows[ended]] = False
        keep = ~ended
        self._rows = rows[keep]
        return self._observe(keep=keep)

    def _move(self, rows: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Apply actions ``a`` of episodes ``rows``; returns which of them chose STOP."""
        raise NotImplementedError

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

    def _append(self, b: int) -> None:
        """Append one episode's viewpoint to its trajectory (the topo walk, node by node)."""
        k = int(self._tl[b])
        if k >= self._tn.shape[1]:
            grow = np.zeros_like(self._tn)
            self._tn, self._tv = np.hstack([self._tn, grow]), np.hstack([self._tv, grow])
        self._tn[b, k], self._tv[b, k] = self.node[b], self.view[b]
        self._tl[b] = k + 1

    def _view_towards(self, src: int, dst: int, default: int) -> int:
        """The candidate view of ``dst`` from ``src`` (the view the agent faces on arriving)."""
        row = self.data.cand_node[src].tolist()
        return int(self.data.cand_view[src, row.index(dst)]) if dst in row else int(default)

    # -- goals and teachers --------------------------------------------------------------------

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
        """The shortest-path teacher's action for each running episode (or ``rows``); following
        it walks a shortest path to the nearest goal (the gold path, where that is one)."""
        rows = self._rows if rows is None else rows
        if not len(rows):
            return np.zeros(0, dtype=np.int64)
        return self._teach(rows)

    def _teach(self, rows: np.ndarray) -> np.ndarray:
        raise NotImplementedError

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
                          goal_class=self._t(self.goal_class[rows]), view_angles=self._t(self._view_angles[heading]))
        if self._tokens is not None:
            tokens, lengths = self._tokens
            obs.instr = self._t(tokens[rows])
            obs.instr_len = self._t(lengths[rows])
        if d.features is not None:
            obs.view_feats = self._t(d.features[node])
        if self.use_depth:
            obs.depth = self._t(d.depth[node])
        if self.use_objects:
            o = d.objects
            obs.objects = Detections(cls=self._t(o["class"][node].astype(np.int64)),
                                     category=self._t(o["category"][node].astype(np.int64)),
                                     instance=self._t(o["instance"][node].astype(np.int64)),
                                     geom=self._t(o["geom"][node]))
        self._observe_space(obs, rows, node, heading)
        return obs

    def _observe_space(self, obs: Observation, rows: np.ndarray, node: np.ndarray, heading: np.ndarray) -> None:
        """A space's own part of the observation (candidates, the map); none by default."""

    def _candidates(self, node: np.ndarray, heading: np.ndarray) -> Candidates:
        d = self.data
        K1 = 1 + int(d.cand_count[node].max(initial=0))
        valid = d.slot_valid[node, :K1]
        rel = d.slot_heading[node, :K1] - heading[:, None] * STEP
        return Candidates(
            angles=self._t(angle_feature(rel, d.slot_elevation[node, :K1], self.tile) * valid[..., None]),
            mask=self._t(d.slot_mask[node, :K1]), node=self._t(d.slot_node[node, :K1]),
            view=self._t(d.slot_view[node, :K1]),
            feats=self._t(d.feature_rows[d.slot_row[node, :K1]]) if d.feature_rows is not None else None)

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
