# CI and `make smoke`: the whole pipeline in a few minutes on 2 cores.
seed: 0
world:
  num_train_houses: 2
  num_heldout_houses: 1
  min_rooms: 4
  max_rooms: 5
  pano_width: 128
  pano_height: 64
  episodes_per_house: 10
  instructions_per_path: 3
