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
partition:
  key_node_fraction: 0.1
clip:
  steps: 100
  batch_size: 64
  widths: [8, 16, 32, 64]
  views_per_house: 800
  eval_views: 200
  warmup: 20
  save_every: 50
speaker:
  steps: 200
  batch_size: 32
  hidden: 96
  word_dim: 48
  lr: 0.005
  dropout: 0.1
  warmup: 20
  save_every: 50
  java_metrics: false   # METEOR's Java start-up takes 20-90 s; the default profile runs it
dreamer:
  # With eq. 8's lambdas all 1, short CPU runs collapse to grey output; at 0.1 for the two
  # adversarial terms and lr 1e-3, reconstruction leads and I_C shows A's layout. 100 steps:
  # the grids at 100 and 200 look the same and score within 0.03 dB PSNR and 0.14 colour
  # distance of each other against the ground-truth swaps (QA), and `make smoke` stays under 2 min.
  steps: 100
  batch: 4
  lr: 0.001
  lambda_adv: 0.1
  lambda_dec: 0.1
  resolution: [64, 128]
  image_every: 50
  checkpoint_every: 50
  ablation_steps: 20
  channels: [16, 32, 32]
  tex_branch: [8, 16, 32]
  tex_channels: 64
  disc_channels: [16, 32, 32]
  tex_dim: 32
  ins_trajectories: 1
dream:
  num_houses: 4
sample:
  target_pairs: 240
caption:
  instructions_per_path: 3
  batch_size: 256
features:
  batch_viewpoints: 16
  dtype: float32
export:
  shard_episodes: 200
  mcap_chunk_bytes: 1048576
qa:
  panorama_houses: 4
  bleu_hypotheses: 500
validation:
  # 34 runs (6 agents x 3 conditions, SSR 2, x 2 seeds) and 6 key-ablation runs; the agents learn the 36
  # training episodes within these updates (tests/stages/nav/test_agents.py).
  updates: {envdrop: 80, vlnbert: 60, cnngru: 60, kimnet: 60, ssr: 60, khvr: 60}
  agent: {kimnet: {pretrain_updates: 20}, ssr: {pretrain_updates: 60}}
  objectgoal: {min_train_houses: 1, min_heldout_houses: 1}
  backtranslate_paths: 60
  # Evaluate every 20 updates on 30 episodes of each split; stop after 3 evaluations without a better
  # val_seen SPL, or at the cap above.
  select_every: 20
  select_episodes: 30
  patience: 3
  bootstrap: 2000
filter:
  follower_updates: 60
  speaker_steps: 30
