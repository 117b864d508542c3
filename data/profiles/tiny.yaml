# CI and `make smoke`: the whole pipeline in a few minutes on 2 cores.
seed: 0
