"""The speaker: describes a trajectory as an instruction (Fried et al. 2018; EnvDrop)."""
from stages.speaker.train import SpeakerConfig, TrainSpeakerStage

__all__ = ["SpeakerConfig", "TrainSpeakerStage"]
