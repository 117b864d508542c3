# R2R twins: the 61 R2R train scans and the 11 val_unseen scans rebuilt on their real
# Matterport3D graphs (world.source twin), with REVERIE's objects and R2R's own instructions as
# the seed pairs (val_seen's episodes are in no training). The paths below are the public files'
# layout as a checkout of this project's CI data holds them (../shared/data, PROVENANCE.md there);
# point them at your own copies with --set (README, "R2R twins"). Nothing is downloaded.
seed: 0
world:
  source: twin
  connectivity: ../shared/data/mp3d/connectivity    # Matterport3DSimulator's connectivity/
  r2r: ../shared/data/r2r                           # R2R_train.json, R2R_val_unseen.json
  reverie: ../shared/data/reverie/bbox_by_scan      # REVERIE's BBox/ folder, or one <scan>.json per scan
  category_mapping: ../shared/data/knowledge/matterport_metadata/category_mapping.tsv
  mp3d_train_split: train
  mp3d_heldout_split: val_unseen
  scans: []            # all of them; e.g. [17DRP5sb8fy, 1LXtFkjw3qL] for a few
  pano_width: 512
  pano_height: 256
partition:
  key_node_fraction: 0.1   # KED: the top 10% by betweenness are key nodes
clip:
  steps: 3000
speaker:
  steps: 4000
  # scored on R2R val_seen (its paths lie in the train houses) against people's references
  eval_splits: [train]
  eval_r2r: ../shared/data/r2r/R2R_val_seen.json
dreamer:
  steps: 300
  batch: 4
  lambda_adv: 0.1
  lambda_dec: 0.1
  resolution: [128, 256]
  ablation_steps: 150
  image_every: 150
dream:
  num_houses: 270
sample:
  target_pairs: 500000
caption:
  instructions_per_path: 3
features:
  batch_viewpoints: 64
  dtype: float16
export:
  shard_episodes: 2000
validation:
  # scored on R2R's own val_seen (in the train houses) and val_unseen (the held-out houses)
  val_seen_r2r: ../shared/data/r2r/R2R_val_seen.json
qa:
  panorama_houses: 6
  bleu_hypotheses: 5000
