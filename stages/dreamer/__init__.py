"""The environmental dreamer (KED sections 3.2-3.4): stages ``train-dreamer`` and ``dream``."""
