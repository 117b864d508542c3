"""Stage ``filter``: the data flywheel over the generated pairs (``stages.nav`` follower)."""
