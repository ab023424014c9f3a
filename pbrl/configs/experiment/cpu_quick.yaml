# @package _global_
# Trains on a 2-core CPU machine in about 30 minutes to a policy whose behaviour responds to w:
# the compact state observation (the camera still renders, for object visibility), small houses,
# short episodes.  pbrl train experiment=cpu_quick task=fleenav
defaults:
  - override /house: small
  - override /model: state_mlp
name: cpu_quick_${env.task}
device: cpu
env:
  max_steps: 150
  resolution: 32
  house:
    change_every: 20
  objectives:
    # The release's threshold (55 of the 169 cells of the 13x13 window) fires at 76% of the reachable
    # positions of these small procedural houses (median 82 unreachable cells; measured over 2,000
    # positions), so safety costs ~0.3 per step everywhere and ObjectNav collapses to an immediate
    # Done. 100 fires at 29% of positions: near walls, corners and clutter, as the objective means.
    safety_threshold: 100
model:
  recurrent:
    hidden_size: 128
collector:
  num_workers: 2
  total_frames: 300000
algo:
  lr: 5.0e-4
  rollout_length: 64
  epochs: 4
  minibatches: 2
  entropy_coef: 0.05     # ObjectNav in small houses collapses to an immediate Done at 0.01 (safety averages -0.3/step)
checkpoint:
  every_frames: 20000
