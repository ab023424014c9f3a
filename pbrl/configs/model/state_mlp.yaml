# @package _global_
# MLP on the compact state observation (pose, goal direction, local occupancy/visited patches).
model:
  visual_encoder:
    name: state_mlp
  weight_encoder:
    name: codebook
    standardize: false   # true: feed (w - 1/K)/sigma_K (docs/training.md)
  weight_conditioning: concat   # concat (the paper) | film
  critic: scalar             # scalar (the paper) | per_objective (1 + K value columns: docs/training.md)
  actor_head: linear         # linear (the paper) | weight_gated (also Σ_k ŵ_k L_k(h): docs/training.md)
env:
  obs_mode: state
