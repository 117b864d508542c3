"""Validation: the navigation environment, the R2R evaluation and object-goal episodes.

``graphs``    every house's navigation graph as the trainers build it, with all-pairs distances
              in flat arrays so that batched lookups are one gather
``metrics``   TL, NE, SR, OSR, SPL, nDTW, sDTW, CLS over many episodes at once; bootstrap
              confidence intervals over seeds and houses
``evaluate``  the R2R leaderboard prediction format, checked and scored (``envdream evaluate``)
``envdata``   what the environment knows of the houses: features, candidates, MatterSim's
              FORWARD / BACKWARD tables, the speaker's tokenizer
``env``       ``GraphNavEnv``: batched navigation with the panoramic, low-level and
              topological-map action spaces, and their teachers
``topomap``   an episode's topological map (visited and seen nodes, distances over its edges)
``views``     per-view depth statistics and object detections, computed once per viewpoint
``episodes``  object-goal episodes (VALIDATION.md section 4) and their SR / SPL
``baselines`` gold paths, stop at the start, and the R2R paper's random walk

The spec is ``VALIDATION.md`` sections 1, 2 and 4; the agents and the ``validate`` stage build
on these modules.
"""
