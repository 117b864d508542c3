"""The navigation library: what the ``filter``, ``views`` and ``validate`` stages and ``envdream
evaluate`` share. Besides ``schemas`` and ``stages.lib`` it reads what other stages make through
their modules (the world's object catalogue and view cutting, the CLIP-like encoder, the speaker
and the sample stage's path rules for back-translation, the MCAP shard reader); no stage but
those three imports it.

``graphs``    every house's navigation graph as the trainers build it, with all-pairs distances
              in flat arrays so that batched lookups are one gather
``envdata``   what the environment knows of the houses: features, candidates, MatterSim's
              FORWARD / BACKWARD tables, the speaker's tokenizer
``env``       the environment's core ``NavEnv``: episodes, observations (what an agent sees),
              ``EnvInfo`` and ``Supervision`` (what only training reads)
``spaces``    the three action spaces over that core (panoramic, low-level, topological map),
              each with its shortest-path teacher; ``make_env``
``topomap``   an episode's topological map (visited and seen nodes, distances over its edges)
``viewstats`` per-view depth statistics and object detections, computed once per viewpoint
``episodes``  object-goal episodes (docs/validation.md section 4) and their SR / SPL
``data``      a validation run's episodes, splits and augmentation pools (S+G, S+B)
``agents``    the six agents, one module each, over ``agents.common`` (rollouts, losses)
``train``     the training loop of every agent's recipe
``metrics``   TL, NE, SR, OSR, SPL, nDTW, sDTW, CLS over many episodes at once; bootstrap
              confidence intervals over seeds and houses
``evaluate``  the R2R leaderboard prediction format, checked and scored (``envdream evaluate``)
``baselines`` gold paths, stop at the start, the R2R paper's random walk, random actions

``docs/validation.md`` sections 1-4 say what these modules build.
"""
