"""The environmental dreamer (KED sections 3.2-3.4): stages ``train-dreamer`` and ``dream``."""
from stages.dreamer.dream import DreamConfig, DreamStage
from stages.dreamer.train import DreamerConfig, TrainDreamerStage

__all__ = ["DreamConfig", "DreamStage", "DreamerConfig", "TrainDreamerStage"]
