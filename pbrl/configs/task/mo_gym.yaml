# @package _global_
# A standard MO-Gymnasium benchmark through TorchRL's MOGymEnv: pbrl train task=mo_gym env_id=minecart-v0
# Its observation is a state vector: model/state_mlp. (The model group cannot be overridden from here –
# Hydra applies a config's defaults overrides only to entries before it in train.yaml's defaults, and
# task comes first – so `pbrl train` picks model=state_mlp for task=mo_gym when the command line names
# neither model= nor experiment=; see pbrl/cli.py TASK_MODELS.)
env_id: minecart-v0
env:
  task: mo_gym
  env_id: ${env_id}
  max_steps: 1000
nu: 3
model:
  keys:
    state: observation
