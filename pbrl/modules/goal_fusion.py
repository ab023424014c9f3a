"""Goal conditioning of the visual features, EmbCLIP-style (paper Sec. 3.2 and Fig. 2).

The image feature map is compressed by 1×1 convolutions (2048 → 128 → 32), a 32-d embedding of
the target category is broadcast over the 7×7 grid and concatenated (64×7×7), and two more 1×1
convolutions (64 → 128 → 32) mix them before flattening to 32·7·7 = 1568 features. FleeNav has no
goal: the embedding is skipped and the mixing convolutions read the 32 compressed channels alone.
:class:`VectorGoalFusion` is the same idea for flat (``state``) features.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["EmbCLIPGoalFusion", "VectorGoalFusion"]


def _goal_index(goal: torch.Tensor, lead: torch.Size, num_goals: int) -> torch.Tensor:
    """Goal category indices shaped like the features' leading dims.

    Accepts indices ``[...]`` or ``[..., 1]``, and one-hot goals ``[..., num_goals]`` (TorchRL's
    default encoding of a ``Discrete`` observation space).
    """
    if goal.is_floating_point():
        raise ValueError(f"goal must be an integer category index, got dtype {goal.dtype}")
    if num_goals > 1 and goal.shape == (*lead, num_goals):
        goal = goal.argmax(-1)
    return goal.reshape(lead).long()  # out-of-range indices are rejected by nn.Embedding (IndexError)


class EmbCLIPGoalFusion(nn.Module):
    """``features [..., C, h, w]`` (+ ``goal [...]``) → flat ``[..., out_channels·h·w]``.

    Args:
        in_channels: channels of the visual feature map (2048 for CLIP RN50).
        grid: its spatial size ``(h, w)``, used to report :attr:`out_features`.
        num_goals: number of target categories (``None`` or ``use_goal=False``: no goal, FleeNav).
        goal_dim: size of the goal embedding (32).
        hidden_channels / out_channels: widths of the 1×1 convolutions (128 / 32).
    """

    def __init__(
        self,
        in_channels: int,
        grid: tuple[int, int] = (7, 7),
        num_goals: int | None = None,
        use_goal: bool = True,
        goal_dim: int = 32,
        hidden_channels: int = 128,
        out_channels: int = 32,
    ):
        super().__init__()
        self.use_goal = bool(use_goal and num_goals)
        self.num_goals = int(num_goals) if self.use_goal else 0
        self.compressor = nn.Sequential(
            nn.Conv2d(in_channels, hidden_channels, 1),
            nn.ReLU(),
            nn.Conv2d(hidden_channels, out_channels, 1),
            nn.ReLU(),
        )
        self.goal_embedding = nn.Embedding(self.num_goals, goal_dim) if self.use_goal else None
        combined = out_channels + (goal_dim if self.use_goal else 0)
        self.combiner = nn.Sequential(
            nn.Conv2d(combined, hidden_channels, 1),
            nn.ReLU(),
            nn.Conv2d(hidden_channels, out_channels, 1),
        )
        self.out_features = out_channels * grid[0] * grid[1]

    def forward(self, features: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        lead = features.shape[:-3]
        x = self.compressor(features.reshape(-1, *features.shape[-3:]))
        if self.use_goal:
            if goal is None:
                raise ValueError("EmbCLIPGoalFusion(use_goal=True) needs the goal category")
            g = self.goal_embedding(_goal_index(goal, lead, self.num_goals).reshape(-1))
            g = g[:, :, None, None].expand(-1, -1, *x.shape[-2:])
            x = torch.cat([x, g], dim=1)
        x = self.combiner(x)
        return x.reshape(*lead, -1)


class VectorGoalFusion(nn.Module):
    """Flat ``features [..., D]`` (+ ``goal [...]``) → ``[..., D + goal_dim]`` by concatenating a goal embedding."""

    def __init__(self, in_features: int, num_goals: int | None = None, use_goal: bool = True, goal_dim: int = 32):
        super().__init__()
        self.use_goal = bool(use_goal and num_goals)
        self.num_goals = int(num_goals) if self.use_goal else 0
        self.goal_embedding = nn.Embedding(self.num_goals, goal_dim) if self.use_goal else None
        self.out_features = int(in_features) + (goal_dim if self.use_goal else 0)

    def forward(self, features: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        if not self.use_goal:
            return features
        if goal is None:
            raise ValueError("VectorGoalFusion(use_goal=True) needs the goal category")
        g = self.goal_embedding(_goal_index(goal, features.shape[:-1], self.num_goals))
        return torch.cat([features, g], dim=-1)
