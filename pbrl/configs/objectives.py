"""``env.objectives``: the entries of the objectives' sub-rewards, their defaults and their checks
(the sub-rewards themselves are ``pbrl/envs/tasks/objectives.py``). Here, below the library, so that
the config schema (``pbrl.configs.schema.ObjectivesConfig``) reads its names and types from it."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ObjectiveConfig:
    """The sub-rewards' parameters (``env.objectives``): defaults here, value checks in :meth:`validate`."""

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
    # Potential-based shaping of safety (ObjectNav; 0 = off, the paper's reward; docs/training.md):
    # Φ = −safety_potential · the least safety penalty a walk from here to the goal still pays
    safety_potential: float = 0.0
    # the distance d in Φ and in the state observation's "nearest unseen instance" (direction, distance):
    # "euclidean" (to the footprint, through walls) or "geodesic" (along the floor to where it is seen)
    object_distance: str = "euclidean"
    # ObjectNav's state observation also gives where the nearest goal instance is from the camera: its
    # bearing in the agent's frame (cos, sin), its elevation relative to the camera's horizon (/60°) and
    # its footprint distance (/10). The region's downhill direction says nothing once the agent stands in
    # the success region; this says which way to turn and look to see the goal (docs/training.md)
    goal_bearing: bool = False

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
        if not math.isfinite(self.safety_potential) or self.safety_potential < 0:
            raise ValueError(f"objectives.safety_potential must be a finite number >= 0, got {self.safety_potential}")
        if self.object_distance not in ("euclidean", "geodesic"):
            raise ValueError(
                f"objectives.object_distance must be 'euclidean' or 'geodesic', got {self.object_distance!r}"
            )
        if self.safety_window % 2 != 1:
            raise ValueError(f"objectives.safety_window must be odd, got {self.safety_window}")
