# A Matterport3D download as the source: the 61 R2R training scans are the source houses (their
# R2R instructions seed the speaker), R2R's 11 val_unseen scans are held out, 270 dreamt houses.
# Point it at your copies (README, "Matterport3D input"):
#   envdream run --profile mp3d --set world.mp3d_root=/data/matterport \
#     --set world.connectivity=/data/Matterport3DSimulator/connectivity --set world.r2r=/data/R2R
seed: 0
world:
  source: mp3d
  mp3d_root: ""          # the folder holding v1/scans/<scan>/ (read only)
  connectivity: ""       # Matterport3DSimulator's connectivity/ folder
  r2r: ""                # R2R_train.json and R2R_val_unseen.json
  mp3d_train_split: train
  mp3d_heldout_split: val_unseen
  mp3d_face_size: 1024   # the download's _sami faces
  mp3d_depth: auto       # the simulator's _skybox_depth_small.png when present, else undistorted depth
  on_missing_viewpoint: stop
  pano_width: 512
  pano_height: 256
partition:
  key_node_fraction: 0.1   # KED: the top 10% by betweenness are key nodes
dreamer:
  # As in default.yaml: sized for a 2-core CPU; with a GPU,
  # `--set dreamer.resolution=[256,512] --set dreamer.steps=3000` is KED-sized.
  steps: 2000
  batch: 4
  lambda_adv: 0.1
  lambda_dec: 0.1
  resolution: [128, 256]
  ablation_steps: 300
dream:
  num_houses: 270
sample:
  target_pairs: 500000   # KED: about 500K instruction-trajectory pairs
caption:
  instructions_per_path: 3
features:
  batch_viewpoints: 64
  dtype: float16
export:
  shard_episodes: 2000
qa:
  panorama_houses: 6
  bleu_hypotheses: 5000
