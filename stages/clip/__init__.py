"""The CLIP-like image/text encoder: model, training stage, and a loader for real CLIP weights."""
from stages.clip.train import ClipConfig, TrainClipStage

__all__ = ["ClipConfig", "TrainClipStage"]
