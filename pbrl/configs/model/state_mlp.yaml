# @package _global_
# MLP on the compact state observation (pose, goal direction, local occupancy/visited patches).
model:
  visual_encoder:
    name: state_mlp
  weight_encoder:
    name: codebook
env:
  obs_mode: state
