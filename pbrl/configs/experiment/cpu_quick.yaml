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
