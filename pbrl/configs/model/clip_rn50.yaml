# @package _global_
# The paper's model: frozen CLIP ResNet-50 on 224x224 RGB (GPU). The pretrained weights are required:
#   model.visual_encoder.weights=/path/to/RN50.pt   (OpenAI TorchScript or open_clip state dict; or open_clip:<tag>)
#   model.visual_encoder.weights=random             (explicitly: a randomly initialised trunk, with a warning;
#                                                    smoke tests and throughput checks, not the paper's setting)
model:
  visual_encoder:
    name: clip_rn50
    weights: ???
  weight_encoder:
    name: codebook
    standardize: false   # true: feed (w - 1/K)/sigma_K (docs/training.md)
  weight_conditioning: concat   # concat (the paper) | film
  critic: scalar             # scalar (the paper) | per_objective (1 + K value columns: docs/training.md)
  actor_head: linear         # linear (the paper) | weight_gated (also Σ_k ŵ_k L_k(h): docs/training.md)
env:
  obs_mode: rgb
  resolution: 224
