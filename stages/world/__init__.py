"""The world stage: procedural houses, their panoramas, navigation graphs and seed instructions."""
from stages.world.stage import WorldConfig, WorldStage

__all__ = ["WorldConfig", "WorldStage"]
