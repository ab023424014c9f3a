"""Visual encoders: output layouts, CLIP freezing and normalisation, CLIP RN50 checkpoint compatibility."""

import pytest
import torch

from pbrl.modules import ClipResNet50, SmallCNN, StateMLP, load_clip_resnet50_weights, make_visual_encoder
from pbrl.modules.visual_encoders import CLIP_MEAN, CLIP_STD


def rgb(*shape):
    return torch.randint(0, 256, (*shape, 3), dtype=torch.uint8)


@pytest.fixture(scope="module")
def clip():
    torch.manual_seed(0)
    return ClipResNet50()


def test_clip_rn50_feature_map_and_frozen(clip):
    out = clip(rgb(1, 1, 224, 224))  # leading [batch, time] dims are kept
    assert out.shape == (1, 1, 2048, 7, 7)
    assert clip.output_shape == (2048, 7, 7)
    assert torch.isfinite(out).all()
    assert not out.requires_grad
    assert not any(p.requires_grad for p in clip.parameters())
    clip.train()
    assert not clip.trunk.training  # BatchNorm statistics stay the pretrained ones
    assert not any(m.training for m in clip.trunk.modules())


def test_clip_preprocessing_resizes_and_normalises(clip):
    frame = torch.full((2, 64, 64, 3), 255, dtype=torch.uint8)
    x, lead = clip.preprocess(frame)
    assert lead == (2,) and x.shape == (2, 3, 224, 224)
    expected = (1 - torch.tensor(CLIP_MEAN)) / torch.tensor(CLIP_STD)
    torch.testing.assert_close(x[0, :, 100, 100], expected)


def openai_rn50_state_dict():
    """Key names and shapes of OpenAI's CLIP RN50 checkpoint, enumerated independently of the module."""
    sd = {}

    def conv(name, cout, cin, k):
        sd[f"visual.{name}.weight"] = torch.randn(cout, cin, k, k, dtype=torch.float16)

    def bn(name, c):
        sd[f"visual.{name}.weight"] = torch.rand(c, dtype=torch.float16) + 0.5
        sd[f"visual.{name}.bias"] = torch.randn(c, dtype=torch.float16)
        sd[f"visual.{name}.running_mean"] = torch.randn(c, dtype=torch.float16)
        sd[f"visual.{name}.running_var"] = torch.rand(c, dtype=torch.float16) + 0.5

    conv("conv1", 32, 3, 3), bn("bn1", 32), conv("conv2", 32, 32, 3), bn("bn2", 32)
    conv("conv3", 64, 32, 3), bn("bn3", 64)
    cin = 64
    for i, (blocks, planes) in enumerate(zip((3, 4, 6, 3), (64, 128, 256, 512))):
        for j in range(blocks):
            p = f"layer{i + 1}.{j}"
            conv(f"{p}.conv1", planes, cin, 1), bn(f"{p}.bn1", planes)
            conv(f"{p}.conv2", planes, planes, 3), bn(f"{p}.bn2", planes)
            conv(f"{p}.conv3", planes * 4, planes, 1), bn(f"{p}.bn3", planes * 4)
            if j == 0:
                conv(f"{p}.downsample.0", planes * 4, cin, 1), bn(f"{p}.downsample.1", planes * 4)
            cin = planes * 4
    sd["visual.attnpool.positional_embedding"] = torch.randn(50, 2048, dtype=torch.float16)
    for proj in ("k_proj", "q_proj", "v_proj"):
        sd[f"visual.attnpool.{proj}.weight"] = torch.randn(2048, 2048, dtype=torch.float16)
        sd[f"visual.attnpool.{proj}.bias"] = torch.randn(2048, dtype=torch.float16)
    sd["visual.attnpool.c_proj.weight"] = torch.randn(1024, 2048, dtype=torch.float16)
    sd["visual.attnpool.c_proj.bias"] = torch.randn(1024, dtype=torch.float16)
    # a few entries of the text tower, which the visual encoder must ignore
    sd["token_embedding.weight"] = torch.randn(8, 4, dtype=torch.float16)
    sd["logit_scale"] = torch.tensor(4.6)
    return sd


def test_openai_rn50_checkpoint_loads_by_key_names(tmp_path):
    sd = openai_rn50_state_dict()
    path = tmp_path / "RN50_state_dict.pt"
    torch.save(sd, path)
    enc = ClipResNet50(weights=path)
    torch.testing.assert_close(
        getattr(enc.trunk.layer3[0].downsample, "1").running_var, sd["visual.layer3.0.downsample.1.running_var"].float()
    )
    torch.testing.assert_close(enc.trunk.conv1.weight, sd["visual.conv1.weight"].float())
    assert enc.trunk.conv1.weight.dtype == torch.float32
    n_trunk = sum(1 for k in sd if k.startswith("visual.") and "attnpool" not in k)
    assert n_trunk == len([k for k in enc.trunk.state_dict() if not k.endswith("num_batches_tracked")])


def test_checkpoint_mismatch_is_rejected():
    sd = openai_rn50_state_dict()
    trunk = ClipResNet50().trunk
    bad_shape = dict(sd, **{"visual.layer4.2.conv3.weight": torch.randn(2048, 512, 3, 3)})
    with pytest.raises(ValueError, match="wrong shapes"):
        load_clip_resnet50_weights(trunk, bad_shape)
    missing = {k: v for k, v in sd.items() if k != "visual.layer2.1.bn2.weight"}
    with pytest.raises(ValueError, match="missing 1 keys"):
        load_clip_resnet50_weights(trunk, missing)
    with pytest.raises(FileNotFoundError):
        ClipResNet50(weights="/nonexistent/RN50.pt")


def test_small_cnn_layout_and_depth():
    cnn = SmallCNN()
    assert cnn(rgb(2, 3, 64, 64)).shape == (2, 3, 256, 7, 7)
    assert cnn(rgb(2, 96, 96)).shape == (2, 256, 7, 7)  # other sizes pooled to the same grid
    depth_cnn = SmallCNN(use_depth=True)
    out = depth_cnn(rgb(2, 64, 64), torch.rand(2, 64, 64, 1))
    assert out.shape == (2, 256, 7, 7) and out.requires_grad
    with pytest.raises(ValueError, match="depth"):
        depth_cnn(rgb(2, 64, 64))


def test_state_mlp():
    mlp = StateMLP(7, hidden=(32,), out_features=16)
    assert mlp(torch.randn(4, 5, 7)).shape == (4, 5, 16)
    assert mlp(torch.randint(0, 5, (3, 7), dtype=torch.int32)).shape == (3, 16)  # integer observations


def test_registry_errors_name_the_valid_choices():
    with pytest.raises(ValueError, match="clip_rn50, small_cnn, state_mlp"):
        make_visual_encoder("resnet18")
    with pytest.raises(ValueError, match="no option"):
        make_visual_encoder("small_cnn", chanels=(8, 8, 8, 8))


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")
def test_torchscript_archive_loads(tmp_path):
    """OpenAI ships RN50.pt as a TorchScript archive of the whole (half-precision) CLIP model."""

    class CLIPLike(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.visual = ClipResNet50().trunk
            self.logit_scale = torch.nn.Parameter(torch.tensor(4.6))

        def forward(self, x):
            return self.visual(x) * self.logit_scale

    model = CLIPLike().half()
    torch.jit.script(model).save(str(tmp_path / "RN50.pt"))
    enc = ClipResNet50(weights=tmp_path / "RN50.pt")
    torch.testing.assert_close(enc.trunk.layer4[2].conv3.weight, model.visual.layer4[2].conv3.weight.float())
