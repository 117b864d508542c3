"""The environmental dreamer (KED sections 3.2-3.4): stages ``train-dreamer`` and ``dream``."""
from stages.dreamer.dream import DreamConfig, DreamStage
from stages.dreamer.config import DreamerConfig
from stages.dreamer.stage import TrainDreamerStage

__all__ = ["DreamConfig", "DreamStage", "DreamerConfig", "TrainDreamerStage"]
