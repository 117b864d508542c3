"""Lazy access to the stages listed in stages.REGISTRY (imported only when a command needs them)."""
from __future__ import annotations

import importlib
from dataclasses import dataclass

from stages import REGISTRY


class ConfigError(Exception):
    """A config file, override or stage name that does not fit the pipeline (names the key)."""


@dataclass(frozen=True)
class StageEntry:
    name: str
    section: str
    stage_ref: str
    config_ref: str

    def _load(self, ref: str):
        module, attr = ref.split(":")
        return getattr(importlib.import_module(module), attr)

    def stage_class(self):
        return self._load(self.stage_ref)

    def config_class(self):
        return self._load(self.config_ref)


ENTRIES = [StageEntry(*row) for row in REGISTRY]


def entry(name: str, entries: tuple[StageEntry, ...] | list[StageEntry] = tuple(ENTRIES)) -> StageEntry:
    for e in entries:
        if e.name == name:
            return e
    raise ConfigError(f"unknown stage {name!r}; stages are: {', '.join(e.name for e in entries)}")
