# The main job: 61 source houses (as Room-to-Room's training split) plus 11 held-out houses
# that no training stage sees, 270 dreamed houses, about 500K instruction-trajectory pairs.
seed: 0
world:
  num_train_houses: 61
  num_heldout_houses: 11
  # Houses like Matterport3D's (docs/design.md, "Procedural houses"; QA's realism section): one to
  # three levels joined by stairs (world.level_shares), outdoor places, 8-12 rooms a level, and
  # viewpoints 2.3 m apart with edges up to 5 m. On the first 30 train houses (scripts/world_probe.py,
  # 2026-12-25): 23 span more than 2 m, 4.8% of edges climb, viewpoints median 98, mean degree
  # 4.05, mean edge 2.25 m (Matterport3D: 60 of 90, 5.2%, 102, 4.06, 2.27 m).
  max_levels: 3
  outdoor: true
  raised_rooms: 0.5
  min_rooms: 8
  max_rooms: 12
  viewpoint_spacing: 2.2
  max_edge_length: 5.0
  pano_width: 512
  pano_height: 256
partition:
  key_node_fraction: 0.1   # KED: the top 10% by betweenness are key nodes
clip:
  # Measured at half the steps on the default world (2026-12-24, `--stages train-clip`): at 1,500
  # steps held-out image-to-text recall@1/@5 was 0.268/0.622 against 0.314/0.720 at 3,000.
  steps: 3000
speaker:
  # At 2,000 steps BLEU-4 0.360 and CIDEr 0.781 on the 825 held-out paths, against 0.370 and
  # 0.799 at 4,000 (the same CLIP-like encoder); 4,000 costs about 2 minutes more on 2 cores
  # with bf16 steps (0.066 s a step in the full run of 2026-12-24 14:52; 4 minutes in fp32).
  steps: 4000
dreamer:
  # Sized for a 2-core CPU: trains and dreams at 256x128, 0.8 s a step in bf16 (1-1.5 s in fp32).
  # 300 steps, not 1000: on the full default run the model at step 300 dreamt within 0.05 dB PSNR, 0.23 colour
  # distance and 0.002 structure of the one at step 1000, against the ground-truth swaps (QA's
  # dreamer table), so the last 700 steps bought nothing for 35 minutes. With a GPU,
  # `--set dreamer.resolution=[256,512] --set dreamer.steps=3000` is KED-sized.
  steps: 300
  batch: 4
  lambda_adv: 0.1   # see tiny.yaml: at 1.0 short CPU runs collapse to grey
  lambda_dec: 0.1
  resolution: [128, 256]
  # The ablation without L_reg is compared with the full model's weights at the same step. On
  # the full default run it found the same at 150 steps as at 300: PSNR 0.01 dB higher without
  # L_reg, a worse semantic match (CLIP cosine distance 0.341 against 0.324 at 150 and 0.318 at
  # 300; Frechet CLIP 0.072 against 0.057 and 0.054). 150 steps halve its 3.6 minutes.
  ablation_steps: 150
  image_every: 150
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
