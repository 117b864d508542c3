"""The CLIP-like image/text encoder: model, training stage, and a loader for real CLIP weights."""
