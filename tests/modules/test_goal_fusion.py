"""EmbCLIP goal fusion: 2048×7×7 (+ goal) → 1568, FleeNav without a goal, flat-feature variant."""

import pytest
import torch

from pbrl.modules import EmbCLIPGoalFusion, VectorGoalFusion


def test_embclip_fusion_shapes_with_goal():
    fusion = EmbCLIPGoalFusion(2048, num_goals=16)
    assert fusion.compressor[0].in_channels == 2048 and fusion.compressor[-2].out_channels == 32
    assert fusion.combiner[0].in_channels == 64 and fusion.combiner[0].out_channels == 128
    assert fusion.goal_embedding.embedding_dim == 32
    out = fusion(torch.randn(2, 3, 2048, 7, 7), torch.randint(0, 16, (2, 3)))
    assert out.shape == (2, 3, 1568) and fusion.out_features == 1568


def test_goal_changes_the_embedding_and_accepts_trailing_singleton():
    fusion = EmbCLIPGoalFusion(256, num_goals=16)
    features = torch.randn(1, 256, 7, 7).expand(2, -1, -1, -1)
    out = fusion(features, torch.tensor([3, 11]))
    assert not torch.allclose(out[0], out[1])
    torch.testing.assert_close(fusion(features, torch.tensor([[3], [11]])), out)
    one_hot = torch.nn.functional.one_hot(torch.tensor([3, 11]), 16)  # TorchRL's encoding of Discrete spaces
    torch.testing.assert_close(fusion(features, one_hot), out)
    with pytest.raises(IndexError, match="out of range"):
        fusion(features, torch.tensor([3, 16]))
    with pytest.raises(ValueError, match="needs the goal"):
        fusion(features)


def test_fleenav_without_goal():
    fusion = EmbCLIPGoalFusion(2048, num_goals=None)
    assert fusion.goal_embedding is None and fusion.combiner[0].in_channels == 32
    assert fusion(torch.randn(2, 2048, 7, 7)).shape == (2, 1568)


def test_vector_goal_fusion():
    fusion = VectorGoalFusion(64, num_goals=5, goal_dim=8)
    assert fusion(torch.randn(4, 64), torch.randint(0, 5, (4,))).shape == (4, 72)
    assert VectorGoalFusion(64, num_goals=None)(torch.randn(4, 64)).shape == (4, 64)
