"""The agents ``make validate`` trains (VALIDATION.md section 3), by name.

Each is a config dataclass and a ``Policy`` (``common``): ``envdrop`` (EnvDrop's follower,
KED's "RCM*" backbone) and ``vlnbert`` (a recurrent VLN-BERT trained from scratch).
"""
from __future__ import annotations

import dataclasses

from stages.validate.agents.common import Policy
from stages.validate.agents.envdrop import EnvDropConfig, EnvDropPolicy
from stages.validate.agents.vlnbert import VLNBertConfig, VLNBertPolicy

AGENTS = {"envdrop": (EnvDropConfig, EnvDropPolicy), "vlnbert": (VLNBertConfig, VLNBertPolicy)}
KEY_IDEA = {"envdrop": "envdrop=none", "vlnbert": "recurrent_state=false"}
"""The override that removes each agent's key idea (VALIDATION.md section 3)."""


def agent_config(name: str, overrides: dict | None = None):
    """The agent's config with ``overrides`` (field -> value); unknown names and fields fail."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; agents are: {', '.join(AGENTS)}")
    cls = AGENTS[name][0]
    fields = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(overrides or {}) - fields)
    if bad:
        raise ValueError(f"agent {name!r} has no setting {bad[0]!r}; settings are: {', '.join(sorted(fields))}")
    return cls(**(overrides or {}))


def make_policy(name: str, cfg, vocab_size: int, feat_dim: int, angle_dim: int) -> Policy:
    return AGENTS[name][1](cfg, vocab_size, feat_dim, angle_dim)
