"""The agents ``make validate`` trains (docs/validation.md section 3), by name.

Each is a config dataclass and a ``Policy`` (``common``): ``envdrop`` (EnvDrop's follower,
KED's "RCM*" backbone), ``vlnbert`` (a recurrent VLN-BERT trained from scratch), ``cnngru``
(seed paper 000, low-level actions), ``kimnet`` (seed paper 001, KIM-Net), ``ssr`` (seed
paper 002, object-goal navigation) and ``khvr`` (seed paper 003, VLN-KHVR on the topological map).
"""
from __future__ import annotations

import dataclasses

from stages.nav.agents.cnngru import CNNGRUConfig, CNNGRUPolicy
from stages.nav.agents.common import Policy
from stages.nav.agents.envdrop import EnvDropConfig, EnvDropPolicy
from stages.nav.agents.khvr import KHVRConfig, KHVRPolicy
from stages.nav.agents.kimnet import KIMNetConfig, KIMNetPolicy
from stages.nav.agents.ssr import SSRConfig, SSRPolicy
from stages.nav.agents.vlnbert import VLNBertConfig, VLNBertPolicy

AGENTS = {"envdrop": (EnvDropConfig, EnvDropPolicy), "vlnbert": (VLNBertConfig, VLNBertPolicy),
          "cnngru": (CNNGRUConfig, CNNGRUPolicy), "kimnet": (KIMNetConfig, KIMNetPolicy),
          "ssr": (SSRConfig, SSRPolicy), "khvr": (KHVRConfig, KHVRPolicy)}
ABLATIONS = {"envdrop": ["envdrop=none"], "vlnbert": ["recurrent_state=false"],
             "cnngru": ["attention=false", "objects=false", "rnn=lstm"],
             "kimnet": ["lam=0.0"], "ssr": ["gcn=false"], "khvr": ["knowledge=false", "history=false"]}
"""Each agent's ablation switches (``setting=value``), the first removing its key idea
(docs/validation.md section 3); cnngru's are its paper's AE2, AE3 and AE1, kimnet's the vision
match's weight lambda at 0 (its Table 2 sweeps 0.4-0.9; self-correction is an inference switch)."""
INFERENCE_SWITCHES = {"kimnet": ["self_correction=false"]}
"""Switches that change only inference: every run of the agent is scored with them too."""
PAPER = {"envdrop": "EnvDrop (Tan et al. 2019), KED's RCM*", "vlnbert": "Recurrent VLN-BERT (Hong et al. 2021)",
         "cnngru": "seed 000: CNN+GRU multimodal fusion", "kimnet": "seed 001: KIM-Net",
         "ssr": "seed 002: SSR (object goals)", "khvr": "seed 003: VLN-KHVR"}
"""The paper each agent comes from, for the report's rows."""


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


def switch_overrides(name: str, switch: str) -> dict:
    """``"setting=value"`` -> {setting: value} typed as the agent's config field."""
    key, _, text = switch.partition("=")
    field = {f.name: f for f in dataclasses.fields(AGENTS[name][0])}.get(key)
    if field is None:
        raise ValueError(f"agent {name!r} has no setting {key!r}")
    default = field.default
    if isinstance(default, bool):
        value = {"true": True, "false": False}[text.lower()]
    elif isinstance(default, (int, float)):
        value = type(default)(text)
    else:
        value = text
    return {key: value}


def make_policy(name: str, cfg, vocab_size: int, feat_dim: int, angle_dim: int, text_encoder=None) -> Policy:
    """The agent's policy; ``text_encoder`` (texts -> (N, D) embeddings) for agents with ``text``."""
    cls = AGENTS[name][1]
    if cls.text:
        return cls(cfg, vocab_size, feat_dim, angle_dim, text_encoder=text_encoder)
    return cls(cfg, vocab_size, feat_dim, angle_dim)
