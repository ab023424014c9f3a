# @package _global_
# Small CNN on 64x64 RGB (CPU); otherwise the paper's architecture.
model:
  visual_encoder:
    name: small_cnn
  weight_encoder:
    name: codebook       # codebook | lookup | raw
    standardize: false   # true: feed (w - 1/K)/sigma_K (docs/training.md)
  weight_conditioning: concat   # concat (the paper) | film
  critic: scalar             # scalar (the paper) | per_objective (1 + K value columns: docs/training.md)
  actor_head: linear         # linear (the paper) | weight_gated (also Σ_k ŵ_k L_k(h): docs/training.md)
env:
  obs_mode: rgb
  resolution: 64
