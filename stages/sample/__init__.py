"""Stage ``sample``: R2R-like trajectories in the generated houses."""
