# The main job: 61 source houses (as Room-to-Room's training split) plus 11 held-out houses
# that no training stage sees, 270 dreamed houses, about 500K instruction-trajectory pairs.
seed: 0
