"""The world stage: source houses (procedural, or a Matterport3D download), their panoramas,
navigation graphs and seed instructions."""
from stages.world.stage import WorldConfig, WorldStage

__all__ = ["WorldConfig", "WorldStage"]
