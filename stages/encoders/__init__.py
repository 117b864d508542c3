"""Image encoders of the features stage beside our own CLIP-like one (stages.clip)."""
