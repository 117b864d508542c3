"""Stage ``features``: per-view features (36 views) of every house."""
