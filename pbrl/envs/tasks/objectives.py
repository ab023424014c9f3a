"""The per-step sub-rewards of the paper's objectives (Supplementary B.1, resolved against the
authors' release; see docs/objectives_and_metrics.md), batched over envs. Each function returns a float tensor [N].
"""

from __future__ import annotations

import torch

from pbrl.configs.objectives import ObjectiveConfig  # the objectives' entries, defaults and checks

OBJECTNAV_OBJECTIVES = ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
FLEENAV_OBJECTIVES = ("time_efficiency", "house_exploration", "safety")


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


def safety_potential(cfg: ObjectiveConfig, cost: torch.Tensor) -> torch.Tensor:
    """Φ [N] of safety's potential-based shaping: minus ``safety_potential`` times the least safety
    penalty still to be paid on the way to the goal (``house_tensors.safety_cost_field``), so that a
    step towards a safer way pays at once, before the cramped cells it avoids. 0 where no way is known
    (a start off the graph), which only drops the shaping there."""
    return -cfg.safety_potential * torch.where(torch.isfinite(cost), cost, torch.zeros_like(cost))


def safety_offsets(cfg: ObjectiveConfig, device) -> torch.Tensor:
    """[W*W, 2] xy offsets of the safety window's cell centres (world-aligned, agent at the centre)."""
    half = cfg.safety_window // 2
    k = torch.arange(-half, half + 1, device=device, dtype=torch.float32) * cfg.safety_cell
    gy, gx = torch.meshgrid(k, k, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)
