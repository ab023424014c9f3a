"""The per-step sub-rewards of the paper's objectives (Supplementary B.1, resolved against the
authors' release; see docs/objectives_and_metrics.md), batched over envs. Each function returns a float tensor [N].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

OBJECTNAV_OBJECTIVES = ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
FLEENAV_OBJECTIVES = ("time_efficiency", "house_exploration", "safety")


@dataclass
class ObjectiveConfig:
    time_penalty: float = -0.01
    path_distance: str = "geodesic"  # or "euclidean" (the release: 3-D distance to the box centre)
    path_progress: str = "running_min"  # or "signed": d_{t-1} - d_t
    house_explore_reward: float = 0.1
    house_explore_cell: float = 0.25
    stop_when_target_seen: bool = False  # the paper's text; the release never stops
    object_found_reward: float = 4.0
    object_exploration_objects: str = "targets"  # or "all": every object of the house counts (the release)
    safety_scale: float = 0.005
    safety_threshold: int = 55
    safety_window: int = 13
    safety_cell: float = 0.25
    safety_target_radius: float = 2.0  # ObjectNav: no safety term within this of a target instance
    # Potential-based shaping of object exploration in the training reward (0 = off, the paper's reward;
    # docs/training.md): Φ = object_potential · (object_found_reward / n_total) · Σ_unseen max(0, 1 − d/R)
    object_potential: float = 0.0
    object_potential_radius: float = 2.0  # R (m): unseen instances farther than this add nothing to Φ
    # the distance d in Φ and in the state observation's "nearest unseen instance" (direction, distance):
    # "euclidean" (to the footprint, through walls) or "geodesic" (along the floor to where it is seen)
    object_distance: str = "euclidean"

    @classmethod
    def from_dict(cls, d: dict | None) -> ObjectiveConfig:
        """From ``env.objectives`` (null = every default); an unknown entry is an error naming it."""
        from pbrl.configs.schema import check_known_keys, field_names

        d = {k: v for k, v in dict(d or {}).items() if v is not None}
        check_known_keys(d, field_names(cls), "objectives config")
        cfg = cls(**d)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        if self.path_distance not in ("geodesic", "euclidean"):
            raise ValueError(f"objectives.path_distance must be 'geodesic' or 'euclidean', got {self.path_distance!r}")
        if self.path_progress not in ("running_min", "signed"):
            raise ValueError(f"objectives.path_progress must be 'running_min' or 'signed', got {self.path_progress!r}")
        if self.object_exploration_objects not in ("targets", "all"):
            raise ValueError(
                "objectives.object_exploration_objects must be 'targets' or 'all', "
                f"got {self.object_exploration_objects!r}"
            )
        if self.object_potential < 0 or self.object_potential_radius <= 0:
            raise ValueError(
                "objectives.object_potential must be >= 0 and object_potential_radius > 0, got "
                f"{self.object_potential} and {self.object_potential_radius}"
            )
        if self.object_distance not in ("euclidean", "geodesic"):
            raise ValueError(
                f"objectives.object_distance must be 'euclidean' or 'geodesic', got {self.object_distance!r}"
            )
        if self.safety_window % 2 != 1:
            raise ValueError(f"objectives.safety_window must be odd, got {self.safety_window}")


def time_efficiency(cfg: ObjectiveConfig, n: int, device) -> torch.Tensor:
    return torch.full((n,), cfg.time_penalty, device=device)


def path_efficiency(
    cfg: ObjectiveConfig, d_prev_best: torch.Tensor, d_prev: torch.Tensor, d_now: torch.Tensor
) -> torch.Tensor:
    """max(d*_{t-1} - d_t, 0) with d* the running minimum (release), or d_{t-1} - d_t (signed)."""
    if cfg.path_progress == "signed":
        r = d_prev - d_now
    else:
        r = torch.clamp(d_prev_best - d_now, min=0)
    return torch.where(torch.isfinite(r), r, torch.zeros_like(r))


def house_exploration(
    cfg: ObjectiveConfig, newly_visited: torch.Tensor, stop: torch.Tensor | None = None
) -> torch.Tensor:
    r = newly_visited.float() * cfg.house_explore_reward
    if stop is not None and cfg.stop_when_target_seen:
        r = torch.where(stop, torch.zeros_like(r), r)
    return r


def object_exploration(cfg: ObjectiveConfig, n_new_visible: torch.Tensor, n_total: torch.Tensor) -> torch.Tensor:
    return cfg.object_found_reward * n_new_visible.float() / n_total.clamp(min=1).float()


def safety(cfg: ObjectiveConfig, n_unreachable: torch.Tensor, active: torch.Tensor | None = None) -> torch.Tensor:
    r = torch.where(
        n_unreachable > cfg.safety_threshold,
        -cfg.safety_scale * n_unreachable.float(),
        torch.zeros_like(n_unreachable, dtype=torch.float32),
    )
    if active is not None:
        r = torch.where(active, r, torch.zeros_like(r))
    return r


def object_potential(
    cfg: ObjectiveConfig, box_distance: torch.Tensor, unseen: torch.Tensor, n_total: torch.Tensor
) -> torch.Tensor:
    """Φ [N] of object exploration's potential-based shaping: each unseen counted instance within R
    adds a share (falling linearly with its distance, 1 at its footprint) of the reward it would pay."""
    g = (1.0 - box_distance / cfg.object_potential_radius).clamp(min=0) * unseen.float()
    return cfg.object_potential * cfg.object_found_reward * g.sum(-1) / n_total.clamp(min=1).float()


def safety_offsets(cfg: ObjectiveConfig, device) -> torch.Tensor:
    """[W*W, 2] xy offsets of the safety window's cell centres (world-aligned, agent at the centre)."""
    half = cfg.safety_window // 2
    k = torch.arange(-half, half + 1, device=device, dtype=torch.float32) * cfg.safety_cell
    gy, gx = torch.meshgrid(k, k, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)
