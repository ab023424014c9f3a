# @package _global_
# Trains on a 2-core CPU machine in about 10 minutes to a policy that does the task and responds to
# w: the render-free grid backend (many envs in one process, geometric visibility), the compact
# state observation, small houses, short episodes. docs/training.md says why each setting is here.
#   pbrl train experiment=cpu_quick task=fleenav
defaults:
  - override /house: small
  - override /model: state_mlp
name: cpu_quick_${env.task}
device: cpu
env:
  backend: grid
  num_envs: 128
  max_steps: 150
  house:
    change_every: 4
    pool: 200
  objectives:
    path_distance: euclidean   # the release's path efficiency (3-D distance to the nearest goal box centre)
    stop_when_target_seen: true  # the paper's rule: no house-exploration reward once a goal was seen
torch_threads: 1         # the envs and the learner share one process: one thread each step is faster here
update_threads: 2        # the PPO update on both cores (the envs idle then): 1.21x training (docs/training.md)
model:
  weight_encoder:
    standardize: true    # feed (w - 1/K)/sigma_K: fed raw, the codebook's mixing stayed uniform (docs/training.md)
  visual_encoder:
    hidden: [256]
    out_features: 128
  recurrent:
    hidden_size: 128
  initial_action_logits: [0.0, 0.0, 0.0, -1.0, 0.0, 0.0]   # Done rarely at first (the "Done trap")
collector:
  num_workers: 1
  total_frames: 1200000
algo:
  lr: 5.0e-4
  rollout_length: 32
  epochs: 4
  minibatches: 4
  clip_epsilon: 0.2
  clip_value: false
  normalize_advantage: batch
  reward_scale: 0.1
  max_grad_norm: 1.0
  entropy_coef: 0.02
  entropy_coef_final: 0.002
  objective_scales:      # sub-reward multipliers in the training reward (docs/training.md); eval tables stay raw
    time_efficiency: 20.25 # 4.5x the per-episode-spread scales (4.5, 2, 2, 2.6, 0.5): house d 1.1-1.2 on 2 seeds (1.5x: 0.21)
    path_efficiency: 9.0
    house_exploration: 9.0
    object_exploration: 11.7
    safety: 2.25
  # scales that large swamp Done when they are there from the start (3x: success 0 at 330k frames), so the
  # objectives come in late: 1/15 of them until the task is learnt, then linearly to all by 700k frames
  objective_scale_schedule: [[0, 0.067], [300000, 0.067], [700000, 1.0]]
checkpoint:
  every_frames: 200000
