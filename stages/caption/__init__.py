"""Stage ``caption``: instructions for the sampled trajectories, written by the speaker."""
