# @package algo
# PPO as in the authors' release (DESIGN.md): Adam 3e-4, clip 0.1, 4 epochs, 1 minibatch.
lr: 3.0e-4
lr_schedule: constant    # constant | linear (to 0 at collector.total_frames)
clip_epsilon: 0.1
value_coef: 0.5
clip_value: true         # clipped value loss
entropy_coef: 0.01
epochs: 4
minibatches: 1           # split along envs (whole sequences stay together for the GRU)
max_grad_norm: 0.5
gamma: 0.99
lmbda: 0.95
normalize_advantage: true
rollout_length: 32       # steps per env per update
rollout_schedule: []     # [[frames, length], ...]: longer rollouts later (paper: [[1e7, 64], [2e7, 128]])
