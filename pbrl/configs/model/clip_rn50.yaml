# @package _global_
# The paper's model: frozen CLIP ResNet-50 on 224x224 RGB (GPU). Pretrained weights from a local file:
#   model.visual_encoder.weights=/path/to/RN50.pt   (OpenAI TorchScript or open_clip state dict)
model:
  visual_encoder:
    name: clip_rn50
    weights: null
  weight_encoder:
    name: codebook
env:
  obs_mode: rgb
  resolution: 224
