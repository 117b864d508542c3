# The main job: 61 source houses (as Room-to-Room's training split) plus 11 held-out houses
# that no training stage sees, 270 dreamed houses, about 500K instruction-trajectory pairs.
seed: 0
world:
  num_train_houses: 61
  num_heldout_houses: 11
  min_rooms: 4
  max_rooms: 12
  pano_width: 512
  pano_height: 256
