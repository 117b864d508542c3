"""Lazy access to the stages listed in stages.REGISTRY."""
from __future__ import annotations

import importlib
from dataclasses import dataclass

from stages import REGISTRY


class StageNotBuilt(Exception):
    """A stage listed in the registry whose module is not written yet."""


@dataclass(frozen=True)
class StageEntry:
    name: str
    section: str
    stage_ref: str
    config_ref: str

    def _load(self, ref: str):
        module, attr = ref.split(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except ModuleNotFoundError as exc:
            if exc.name and module.startswith(exc.name):
                raise StageNotBuilt(f"stage {self.name!r} is not built yet ({module} does not exist)") from None
            raise
        except AttributeError:
            raise StageNotBuilt(f"stage {self.name!r} is not built yet ({ref} is missing)") from None

    def stage_class(self):
        return self._load(self.stage_ref)

    def config_class(self):
        return self._load(self.config_ref)


ENTRIES = [StageEntry(*row) for row in REGISTRY]
BY_NAME = {e.name: e for e in ENTRIES}


def entry(name: str) -> StageEntry:
    if name not in BY_NAME:
        raise KeyError(f"unknown stage {name!r}; stages are: {', '.join(BY_NAME)}")
    return BY_NAME[name]
