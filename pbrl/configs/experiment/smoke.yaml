# @package _global_
# Seconds, for CI: a few hundred steps, a checkpoint, and (with resume=true) a continuation.
defaults:
  - override /house: small
  - override /model: state_mlp
name: smoke_${env.task}
device: cpu
env:
  max_steps: 40
  resolution: 32
model:
  recurrent:
    hidden_size: 32
collector:
  num_workers: 1
  total_frames: 256
algo:
  rollout_length: 32
  epochs: 2
checkpoint:
  every_frames: 128
logging:
  wandb: true
