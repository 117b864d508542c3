"""Stage ``views``: per-view depth statistics and object detections (``stages.nav.viewstats``)."""
