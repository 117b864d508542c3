"""The speaker: describes a trajectory as an instruction (Fried et al. 2018; EnvDrop)."""
