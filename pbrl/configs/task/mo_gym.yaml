# @package _global_
# A standard MO-Gymnasium benchmark through TorchRL's MOGymEnv: pbrl train task=mo_gym env_id=minecart-v0
defaults:
  - override /model: state_mlp
env_id: minecart-v0
env:
  task: mo_gym
  env_id: ${env_id}
  max_steps: 1000
nu: 3
model:
  keys:
    state: observation
