"""Stage ``validate``: trains the included agents (``stages.nav``) with and without the generated
data and gathers the runs (``results``); the protocol is ``docs/validation.md``."""
