"""Typed configuration: one pydantic section per stage, profiles as YAML, overrides.

The resolved config is what decides the outputs; it is saved in ``manifest.json``. Runtime
choices that do not change outputs (executor, workers, Ray address) live in ``RunOptions``.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from pipeline.registry import ENTRIES, ConfigError, StageEntry
from schemas.layout import LAYOUT

PROFILES_DIR = Path(__file__).resolve().parent.parent / "data" / "profiles"


class GlobalConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    profile: str = Field("default", description="Name of the profile this config came from.")
    seed: int = Field(0, description="Run seed; every stage derives its randomness from it.")
    device: str = Field("auto", description="Torch device: auto (cuda when present), cpu or cuda.")


@functools.cache
def built_sections(entries: tuple[StageEntry, ...] = tuple(ENTRIES)) -> dict[str, type[BaseModel]]:
    """Config sections of the stages, keyed by section name."""
    return {e.section: e.config_class() for e in entries}


@functools.cache
def pipeline_config_model(entries: tuple[StageEntry, ...] = tuple(ENTRIES)) -> type[BaseModel]:
    """The whole config: global fields plus one section per stage of ``entries``."""
    fields: dict[str, Any] = {
        name: (cls, Field(default_factory=cls, description=f"Config of the {name} stage."))
        for name, cls in built_sections(entries).items()
    }
    return create_model("PipelineConfig", __base__=GlobalConfig, **fields)


def _load_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _apply_override(data: dict, item: str) -> dict:
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected key=value (for example world.num_train_houses=4)")
    key, raw = item.split("=", 1)
    value = yaml.safe_load(raw) if raw.strip() else ""
    node: Any = value
    for part in reversed(key.strip().split(".")):
        node = {part: node}
    return _merge(data, node)


def _explain(err: ValidationError, source: str, entries: tuple[StageEntry, ...]) -> ConfigError:
    first = err.errors()[0]
    key = ".".join(str(p) for p in first["loc"])
    if first["type"] == "extra_forbidden":
        return ConfigError(f"{source}: unknown config key {key!r}")
    return ConfigError(f"{source}: config key {key!r}: {first['msg']}")


def load_config(
    profile: str = "default",
    config_file: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    entries: tuple[StageEntry, ...] = tuple(ENTRIES),
    profiles_dir: Path = PROFILES_DIR,
) -> BaseModel:
    """Resolve profile YAML, then an optional config file, then ``--set`` overrides."""
    profile_path = profiles_dir / f"{profile}.yaml"
    if not profile_path.exists():
        names = sorted(p.stem for p in profiles_dir.glob("*.yaml"))
        raise ConfigError(f"unknown profile {profile!r}; profiles are: {', '.join(names)}")
    data = _merge({"profile": profile}, _load_yaml(profile_path))
    source = str(profile_path)
    if config_file is not None:
        data = _merge(data, _load_yaml(Path(config_file)))
        source = str(config_file)
    for item in overrides:
        data = _apply_override(data, item)
    if overrides:
        source += " + --set"
    return config_from_dict(data, entries, source)


def config_from_dict(data: dict, entries: tuple[StageEntry, ...] = tuple(ENTRIES),
                     source: str = LAYOUT.manifest_path.name) -> BaseModel:
    """Validate a config mapping (a resolved profile, or the one saved in a manifest)."""
    try:
        return pipeline_config_model(tuple(entries)).model_validate(data)
    except ValidationError as exc:
        raise _explain(exc, source, tuple(entries)) from None


def resolve_device(device: str) -> str:
    if device != "auto":
        return device
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


@dataclass
class RunOptions:
    """How to run, as opposed to what to compute: never part of a stage's fingerprint."""

    executor: str = "local"
    workers: int = 0  # 0 = number of cores
    ray_address: str | None = None
    progress: bool = True
