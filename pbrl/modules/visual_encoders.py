"""Observation encoders (paper Sec. 3.2, "Visual Encoder Using CLIP"; docs/design.md, "Model").

Three encoders with the same role — turn one observation into the feature that goal fusion reads:

* :class:`ClipResNet50` — the paper's frozen CLIP ResNet-50: 224×224 RGB → 2048×7×7 (the trunk of
  CLIP's *ModifiedResNet* without its attention pool). Its parameter names follow CLIP's, so an
  OpenAI or open_clip RN50 checkpoint loads into it (:func:`load_clip_resnet50_weights`).
* :class:`SmallCNN` — a trainable conv stack for 64×64 frames on CPU with the same layout role
  (C×7×7 feature map), optionally reading depth as a fourth channel.
* :class:`StateMLP` — an MLP for compact ``state`` vectors (and MO-Gymnasium vector observations).

Images arrive as the env produces them, ``uint8 [..., H, W, 3]`` channels-last; any number of
leading batch/time dimensions is accepted and kept.
"""

from __future__ import annotations

import inspect
import os
import zipfile
from collections import OrderedDict

import torch
from torch import nn
from torch.nn import functional as F

__all__ = [
    "CLIP_MEAN",
    "CLIP_STD",
    "ClipResNet50",
    "SmallCNN",
    "StateMLP",
    "VISUAL_ENCODERS",
    "load_clip_resnet50_weights",
    "make_visual_encoder",
]

#: CLIP's image normalisation (the statistics of its training set, in RGB order).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def _to_chw_float(rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
    """``[..., H, W, C]`` (uint8 0–255 or float 0–1) → ``[N, C, H, W]`` float in [0, 1], plus the leading shape."""
    lead = rgb.shape[:-3]
    x = rgb.reshape(-1, *rgb.shape[-3:]).permute(0, 3, 1, 2)
    if x.dtype == torch.uint8:
        x = x.float().div_(255.0)
    else:
        x = x.float()
    return x, lead


# ---------------------------------------------------------------------------------------------
# CLIP ResNet-50 (Radford et al. 2021, Sec. 2.4): a ResNet-50 with a 3-conv stem and average-pool
# downsampling ("anti-aliased" strided convolutions). Written from the paper's description; the
# attribute names match CLIP's checkpoints (conv1/bn1 ... layer4, downsample "0"/"1").
# ---------------------------------------------------------------------------------------------
class ClipBottleneck(nn.Module):
    """Bottleneck block of CLIP's ResNet: 1×1 → 3×3 → (avg-pool if strided) → 1×1, ×4 expansion."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1):
        super().__init__()
        out = planes * self.expansion
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        # Strides are taken by an average pool, never by a convolution.
        self.avgpool = nn.AvgPool2d(stride) if stride > 1 else nn.Identity()
        self.conv3 = nn.Conv2d(planes, out, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(out)
        self.downsample = None
        if stride > 1 or inplanes != out:
            self.downsample = nn.Sequential(
                OrderedDict(
                    [
                        ("-1", nn.AvgPool2d(stride) if stride > 1 else nn.Identity()),
                        ("0", nn.Conv2d(inplanes, out, 1, bias=False)),
                        ("1", nn.BatchNorm2d(out)),
                    ]
                )
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(self.avgpool(y)))
        identity = x if self.downsample is None else self.downsample(x)
        return F.relu(y + identity)


class ClipResNetTrunk(nn.Module):
    """CLIP's ModifiedResNet up to ``layer4`` (no attention pool): [N,3,224,224] → [N, 32·width, 7, 7]."""

    def __init__(self, layers: tuple[int, ...] = (3, 4, 6, 3), width: int = 64):
        super().__init__()
        self.conv1 = nn.Conv2d(3, width // 2, 3, stride=2, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(width // 2)
        self.conv2 = nn.Conv2d(width // 2, width // 2, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(width // 2)
        self.conv3 = nn.Conv2d(width // 2, width, 3, padding=1, bias=False)
        self.bn3 = nn.BatchNorm2d(width)
        self.avgpool = nn.AvgPool2d(2)
        inplanes = width
        stages = []
        for i, blocks in enumerate(layers):
            planes = width * 2**i
            stride = 1 if i == 0 else 2
            stage = [ClipBottleneck(inplanes, planes, stride)]
            inplanes = planes * ClipBottleneck.expansion
            stage += [ClipBottleneck(inplanes, planes) for _ in range(blocks - 1)]
            stages.append(nn.Sequential(*stage))
        self.layer1, self.layer2, self.layer3, self.layer4 = stages
        self.out_channels = inplanes

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.avgpool(x)
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


class ClipResNet50(nn.Module):
    """Frozen CLIP ResNet-50: ``rgb [..., H, W, 3]`` → ``[..., 2048, 7, 7]`` (paper Sec. 3.2).

    Frames are resized to ``image_size`` (224) when they differ and normalised with CLIP's
    statistics. With ``frozen=True`` (the paper's setting) the weights never receive gradients and
    BatchNorm stays in eval mode whatever ``.train()`` says, so the pretrained statistics survive
    PPO updates.

    Args:
        weights: path to a local checkpoint (OpenAI ``RN50.pt``, an open_clip state dict, or a bare
            visual-trunk state dict), ``"open_clip:<pretrained tag>"`` to fetch through open_clip when
            online, or ``None`` for random weights (tests).
        frozen: freeze the encoder (default ``True``).
        image_size: side of the square input of the network.
    """

    def __init__(self, weights: str | os.PathLike | None = None, frozen: bool = True, image_size: int = 224):
        super().__init__()
        self.trunk = ClipResNetTrunk()
        self.image_size = int(image_size)
        self.register_buffer("mean", torch.tensor(CLIP_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(CLIP_STD).view(1, 3, 1, 1), persistent=False)
        if weights is not None:
            load_clip_resnet50_weights(self.trunk, weights)
        self.frozen = bool(frozen)
        if self.frozen:
            self.trunk.requires_grad_(False)
            self.trunk.eval()
        grid = self.image_size // 32
        self.output_shape = (self.trunk.out_channels, grid, grid)

    def train(self, mode: bool = True) -> ClipResNet50:
        super().train(mode)
        if self.frozen:
            self.trunk.eval()
        return self

    def preprocess(self, rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
        """uint8 ``[..., H, W, 3]`` → normalised float ``[N, 3, S, S]`` (S = ``image_size``)."""
        x, lead = _to_chw_float(rgb)
        if x.shape[-2:] != (self.image_size, self.image_size):
            x = F.interpolate(
                x, size=(self.image_size, self.image_size), mode="bilinear", align_corners=False, antialias=True
            )
        return (x - self.mean) / self.std, lead

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        x, lead = self.preprocess(rgb)
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            features = self.trunk(x)
        return features.reshape(*lead, *features.shape[1:])


def _is_torchscript_archive(path: str) -> bool:
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        return any(name.endswith("constants.pkl") for name in archive.namelist())


def _read_checkpoint(source: str | os.PathLike) -> dict[str, torch.Tensor]:
    """State dict from a local file or, for ``"open_clip:<tag>"``, from open_clip's pretrained source."""
    source = str(source)
    if source.startswith("open_clip:"):
        try:
            import open_clip
        except Exception as err:  # open_clip needs a torchvision that imports beside this torch
            raise ImportError(
                f"loading CLIP weights {source!r} needs a working `open_clip_torch` (and torchvision); "
                "download the RN50 checkpoint elsewhere and give its local path instead"
            ) from err
        model = open_clip.create_model("RN50", pretrained=source.split(":", 1)[1] or "openai")
        return {f"visual.{k}": v for k, v in model.visual.state_dict().items()}
    if not os.path.isfile(source):
        raise FileNotFoundError(f"CLIP ResNet-50 checkpoint not found: {source}")
    if source.endswith(".safetensors"):
        from safetensors.torch import load_file

        return load_file(source)
    if _is_torchscript_archive(source):
        # OpenAI's RN50.pt is a TorchScript archive of the whole CLIP model, not a pickled state dict.
        return dict(torch.jit.load(source, map_location="cpu").state_dict())
    checkpoint = torch.load(source, map_location="cpu", weights_only=True)
    if isinstance(checkpoint, dict) and "state_dict" in checkpoint and isinstance(checkpoint["state_dict"], dict):
        checkpoint = checkpoint["state_dict"]
    if not isinstance(checkpoint, dict):
        raise ValueError(f"{source}: expected a state dict, got {type(checkpoint).__name__}")
    return checkpoint


def load_clip_resnet50_weights(trunk: ClipResNetTrunk, source: str | os.PathLike | dict) -> None:
    """Load a CLIP RN50 checkpoint into ``trunk`` (in place).

    Accepts the whole CLIP model (keys ``visual.*``; the text tower is ignored), an open_clip model
    (possibly under ``module.``), or the visual tower alone. The attention pool (``attnpool.*``) is
    not part of the 2048×7×7 trunk and is dropped. Every trunk tensor must be present with its exact
    shape; half-precision checkpoints are cast to the trunk's dtype.
    """
    state = source if isinstance(source, dict) else _read_checkpoint(source)
    state = {(k[len("module.") :] if k.startswith("module.") else k): v for k, v in state.items()}
    if any(k.startswith("visual.") for k in state):
        state = {k[len("visual.") :]: v for k, v in state.items() if k.startswith("visual.")}
    state = {k: v for k, v in state.items() if not k.startswith("attnpool.")}
    expected = trunk.state_dict()
    unexpected = sorted(set(state) - set(expected))
    missing = sorted(k for k in set(expected) - set(state) if not k.endswith("num_batches_tracked"))
    if unexpected or missing:
        raise ValueError(
            "checkpoint is not a CLIP ResNet-50: "
            f"missing {len(missing)} keys (e.g. {missing[:3]}), unexpected {len(unexpected)} (e.g. {unexpected[:3]})"
        )
    wrong = [
        f"{k}: {tuple(v.shape)} vs {tuple(expected[k].shape)}" for k, v in state.items() if v.shape != expected[k].shape
    ]
    if wrong:
        raise ValueError(f"checkpoint tensors have the wrong shapes for CLIP ResNet-50: {wrong[:3]}")
    trunk.load_state_dict(state, strict=False)


# ---------------------------------------------------------------------------------------------
class SmallCNN(nn.Module):
    """Trainable conv stack for small frames on CPU: ``rgb [..., 64, 64, 3]`` → ``[..., C, 7, 7]``.

    Four 3×3/2×2 convolutions (stride 2, 2, 2, 1) take 64×64 to exactly 7×7; other sizes are
    brought to ``grid`` by adaptive average pooling, so the feature map always has the layout the
    goal fusion expects from CLIP. ``use_depth`` appends ``depth [..., H, W, 1]`` (times
    ``depth_scale``) as a fourth input channel.
    """

    def __init__(
        self,
        channels: tuple[int, ...] = (32, 64, 128, 256),
        grid: int = 7,
        use_depth: bool = False,
        depth_scale: float = 1.0,
    ):
        super().__init__()
        if len(channels) != 4:
            raise ValueError(f"SmallCNN takes 4 channel widths, got {channels}")
        c1, c2, c3, c4 = channels
        self.use_depth = bool(use_depth)
        self.depth_scale = float(depth_scale)
        self.net = nn.Sequential(
            nn.Conv2d(4 if self.use_depth else 3, c1, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c3, c4, 2, stride=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(grid),
        )
        self.output_shape = (c4, grid, grid)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        x, lead = _to_chw_float(rgb)
        x = x - 0.5
        if self.use_depth:
            if depth is None:
                raise ValueError("SmallCNN(use_depth=True) needs a depth image")
            d = depth.reshape(-1, *depth.shape[-3:]).permute(0, 3, 1, 2).float() * self.depth_scale
            x = torch.cat([x, d], dim=1)
        features = self.net(x)
        return features.reshape(*lead, *features.shape[1:])


class StateMLP(nn.Module):
    """MLP over a compact state vector: ``state [..., S]`` → ``[..., out_features]`` (ReLU hidden layers)."""

    def __init__(self, in_features: int, hidden: tuple[int, ...] = (256, 256), out_features: int = 256):
        super().__init__()
        layers: list[nn.Module] = []
        width = int(in_features)
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers += [nn.Linear(width, out_features), nn.ReLU()]
        self.net = nn.Sequential(*layers)
        self.in_features = int(in_features)
        self.output_shape = (int(out_features),)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.net(state.float())


#: Observation encoders by the name a model config uses.
VISUAL_ENCODERS: dict[str, type[nn.Module]] = {
    "clip_rn50": ClipResNet50,
    "small_cnn": SmallCNN,
    "state_mlp": StateMLP,
}


def make_visual_encoder(name: str, **kwargs) -> nn.Module:
    """Build the encoder registered as ``name``; unknown names or options raise ``ValueError``."""
    if name not in VISUAL_ENCODERS:
        raise ValueError(f"unknown visual encoder {name!r}; valid names: {', '.join(sorted(VISUAL_ENCODERS))}")
    cls = VISUAL_ENCODERS[name]
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise ValueError(
            f"visual encoder {name!r} has no option(s) {sorted(unknown)}; valid options: {sorted(allowed)}"
        )
    return cls(**kwargs)
