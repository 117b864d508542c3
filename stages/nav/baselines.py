"""The sanity baselines of an evaluation table: gold paths, stop at the start, a random walk,
and (object goals) uniformly random actions.

The random walk is the R2R paper's (Matterport3DSimulator ``tasks/R2R/agent.py``
``RandomAgent`` @589d091b): turn right a random 0-11 times, then go FORWARD five times
(turning right instead whenever nothing is navigable in view) and stop; 30 actions at most.
It runs in the low-level action space of ``NavEnv``, whose FORWARD is MatterSim's. The
R2R paper reports SR 16.3% for it on val unseen.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from stages.nav.env import NavEnv, NavEpisode
from stages.nav.spaces import Low, make_env
from stages.nav.envdata import EnvData

RANDOM_FORWARD_STEPS = 5
RANDOM_MAX_ACTIONS = 30


def gold_predictions(episodes: Sequence[NavEpisode]) -> list[dict]:
    return [{"instr_id": e.instr_id, "trajectory": [[vp, 0.0, 0.0] for vp in e.path]} for e in episodes]


def stop_predictions(episodes: Sequence[NavEpisode]) -> list[dict]:
    return [{"instr_id": e.instr_id, "trajectory": [[e.path[0], 0.0, 0.0]]} for e in episodes]


def random_walk_predictions(data: EnvData, episodes: Sequence[NavEpisode], seed: int = 1,
                            batch_size: int = 1024) -> list[dict]:
    """The R2R random agent's trajectories (see the module docstring), in batches."""
    rng = np.random.default_rng(seed)
    out: list[dict] = []
    env = make_env(data, "lowlevel", max_steps=RANDOM_MAX_ACTIONS + 1)
    for lo in range(0, len(episodes), batch_size):
        batch = list(episodes[lo:lo + batch_size])
        obs = env.reset(batch)
        count = rng.integers(-11, 1, size=len(batch))  # random.sample(range(-11, 1)) per episode
        for _ in range(RANDOM_MAX_ACTIONS):
            if not len(obs):
                break
            rows = obs.rows.numpy()
            c = count[rows]
            can_move = data.forward[obs.node.numpy(), obs.view.numpy()] >= 0
            act = np.where(c >= RANDOM_FORWARD_STEPS, Low.STOP,
                           np.where(c < 0, Low.RIGHT, np.where(can_move, Low.FORWARD, Low.RIGHT)))
            count[rows] += (c < 0) | ((c < RANDOM_FORWARD_STEPS) & can_move)
            obs = env.step(act)
        out += env.predictions()
    return out


def random_action_outcomes(env: NavEnv, episodes: Sequence[NavEpisode], actions: Iterable[int], seed: int = 0):
    """Every episode run with actions drawn uniformly from ``actions`` (one batch, so that a seed
    draws the same actions for the same episodes): ((flat, lengths), final views, stopped,
    actions taken), as ``predict(..., outcomes=True)`` returns them."""
    rng = np.random.default_rng(seed)
    choices = np.array([int(a) for a in actions])
    obs = env.reset(episodes)
    while len(obs):
        obs = env.step(rng.choice(choices, len(obs)))
    return env.paths(), env.final_views(), env.stopped, env.steps
