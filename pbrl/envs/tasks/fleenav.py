"""PBRL-FleeNav-v0: get as far from the start as the house allows.

``FleeNavRules`` is the task (backend-free, batched torch); ``FleeNavEnv`` is its ManiSkill/SAPIEN env.
"""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.registration import register_env

from pbrl.envs.tasks import objectives as O
from pbrl.envs.tasks.house_tensors import pad_to
from pbrl.envs.tasks.navigation import HouseNavigationEnv
from pbrl.envs.tasks.rules import DONE, NavigationRules

DONE_DISTANCE_SCALE = 2.0


class FleeNavRules(NavigationRules):
    """**Task:** flee navigation (Sec. 3.1): maximise the distance from the initial location.

    **Randomisations:** start cell and heading as in ObjectNav (no goal category).

    **Success** (a score in [0, 1]): ℓ/ℓ_max, the Euclidean distance start → last position over the
    largest Euclidean distance start → any reachable cell. The episode ends on ``Done`` or after T.

    **Sub-rewards (K = 3):** time efficiency, house exploration, safety (no target, so safety is
    always active). **Task reward** (unweighted; the release's "far from initial"): new record
    distance from the start, max(d_t − max_{s<t} d_s, 0), plus progress toward the reachable cell
    farthest from the start (running minimum of its geodesic distance), plus 2.0 × the distance from
    the start on ``Done``. With ``weighted_distance=True`` that term becomes a 4th weighted
    objective ("far_from_initial") instead, as the release's scripts weight it.
    Metrics: success, PLOPL (min(path, optimal)/optimal), distance to furthest, episode length.
    """

    METRICS = ("success", "plopl", "distance_to_furthest", "episode_length", "collisions")
    STATE_TASK_DIM = 3

    def __init__(self, *args, weighted_distance: bool = False, distance: str = "geodesic", **kwargs):
        if distance not in ("geodesic", "euclidean"):
            raise ValueError(f"fleenav distance must be 'geodesic' or 'euclidean', got {distance!r}")
        self.weighted_distance = weighted_distance
        self.distance = distance
        self.OBJECTIVES = fleenav_objectives(weighted_distance)
        super().__init__(*args, **kwargs)
        if self.obj_cfg.object_potential > 0 or self.obj_cfg.object_distance != "euclidean":
            raise ValueError(
                "objectives.object_potential and object_distance shape object exploration, "
                "which FleeNav does not have (its objectives: " + ", ".join(self.OBJECTIVES) + ")"
            )
        if self.obj_cfg.safety_potential > 0:
            raise ValueError(
                "objectives.safety_potential shapes safety on the way to a goal, which FleeNav does not have"
            )

    def _alloc_task_state(self):
        n, d = self.num_envs, self.device
        self.start_field = torch.full((n, 1, 1), float("inf"), device=d)
        self.far_field = torch.full((n, 1, 1), float("inf"), device=d)
        self.far_point = torch.zeros(n, 2, device=d)
        self.max_euclidean = torch.ones(n, device=d)
        self.record = torch.zeros(n, device=d)
        self.far_best = torch.zeros(n, device=d)
        self.optimal = torch.zeros(n, device=d)

    def _pad_task_rasters(self, h, w):
        self.start_field = pad_to(self.start_field, (self.num_envs, h, w), float("inf"))
        self.far_field = pad_to(self.far_field, (self.num_envs, h, w), float("inf"))

    def _sample_episode(self, i, house, rng, options):
        grid = house.grid
        cells = np.argwhere(grid.reachable)
        if "start_position" in options:
            start = np.asarray(options["start_position"], np.float64)
            if not grid.is_reachable(start):
                raise ValueError(f"start_position {start.tolist()} is not a reachable position")
        else:
            start = grid.cell_to_world(cells[int(rng.randint(len(cells)))])
        from_start = self.field_cache.to_point(house, start)
        world = grid.cell_to_world(cells)
        if self.distance == "geodesic":
            far = cells[int(np.argmax(from_start[cells[:, 0], cells[:, 1]]))]
        else:
            far = cells[int(np.argmax(np.linalg.norm(world - start, axis=1)))]
        far_xy = grid.cell_to_world(far)
        to_far = self.field_cache.to_point(house, far_xy)
        h, w = grid.shape
        for dst, f in ((self.start_field, from_start), (self.far_field, to_far)):
            dst[i] = float("inf")
            dst[i, :h, :w] = torch.as_tensor(f, device=self.device)
        self.far_point[i] = torch.as_tensor(far_xy, dtype=torch.float32, device=self.device)
        self.max_euclidean[i] = float(max(np.linalg.norm(world - start, axis=1).max(), 1e-6))
        heading = int(options["start_heading"]) if "start_heading" in options else self.random_heading(rng)
        return start, heading

    def _from_start(self) -> torch.Tensor:
        if self.distance == "geodesic":
            d = self.at_agent(self.start_field, float("inf"))
            return torch.where(torch.isfinite(d), d, torch.linalg.norm(self.pos - self.start_pos, dim=-1))
        return torch.linalg.norm(self.pos - self.start_pos, dim=-1)

    def _to_far(self) -> torch.Tensor:
        if self.distance == "geodesic":
            d = self.at_agent(self.far_field, float("inf"))
            return torch.where(torch.isfinite(d), d, torch.linalg.norm(self.pos - self.far_point, dim=-1))
        return torch.linalg.norm(self.pos - self.far_point, dim=-1)

    def _reset_task_state(self, idx):
        self.record[idx] = 0.0
        d = self._to_far()
        self.far_best[idx] = d[idx]
        self.optimal[idx] = d[idx]

    def _task_step_pose(self, a):
        """Every FleeNav reward depends on the pose alone: the whole step runs here."""
        sub, task, success = self._flee_step(a)
        return {"sub_rewards": sub, "task_reward": task, "success": success, "metrics": self._pose_metrics()}

    def _task_step(self, a, pose):
        return pose["sub_rewards"], pose["task_reward"], pose["success"]

    def _flee_step(self, a):
        cfg, n = self.obj_cfg, self.num_envs
        newly_visited = self._mark_visited()
        d0 = self._from_start()
        dfar = self._to_far()
        far_term = torch.clamp(d0 - self.record, min=0) + torch.clamp(self.far_best - dfar, min=0)
        far_term = far_term + (a == DONE).float() * DONE_DISTANCE_SCALE * d0
        self.record = torch.maximum(self.record, d0)
        self.far_best = torch.minimum(self.far_best, dfar)
        subs = [
            O.time_efficiency(cfg, n, self.device),
            O.house_exploration(cfg, newly_visited),
            O.safety(cfg, self.unreachable_in_window()),
        ]
        if self.weighted_distance:
            subs.append(far_term)
            task = torch.zeros(n, device=self.device)
        else:
            task = far_term
        success = (torch.linalg.norm(self.pos - self.start_pos, dim=-1) / self.max_euclidean).clamp(max=1.0)
        return torch.stack(subs, -1), task, success

    def _episode_metrics(self, success, pose):
        return pose["metrics"]

    def _pose_metrics(self) -> dict:
        plopl = torch.where(
            self.optimal > 0,
            torch.minimum(self.path_length, self.optimal) / self.optimal.clamp(min=1e-6),
            (self.path_length == 0).float(),
        )
        return {"plopl": plopl, "distance_to_furthest": self._to_far(), "episode_length": self.elapsed.float()}

    def _state_task_part(self):
        """Displacement from the start in the agent's frame (/10) and distance from the start (/10)."""
        v = self.pos - self.start_pos
        h = self.heading()
        c, s = torch.cos(h), torch.sin(h)
        local = torch.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], -1)
        return torch.cat([local / 10, (self._from_start() / 10)[:, None]], -1)


def fleenav_objectives(weighted_distance: bool) -> tuple[str, ...]:
    return O.FLEENAV_OBJECTIVES + (("far_from_initial",) if weighted_distance else ())


@register_env("PBRL-FleeNav-v0", max_episode_steps=None)
class FleeNavEnv(HouseNavigationEnv):
    """FleeNav (``FleeNavRules``) in a ManiSkill scene rendered by SAPIEN."""

    RULES = FleeNavRules

    def __init__(self, *args, weighted_distance: bool = False, distance: str = "geodesic", **kwargs):
        if distance not in ("geodesic", "euclidean"):
            raise ValueError(f"fleenav distance must be 'geodesic' or 'euclidean', got {distance!r}")
        self._task_kwargs = dict(weighted_distance=weighted_distance, distance=distance)
        self.OBJECTIVES = fleenav_objectives(weighted_distance)
        super().__init__(*args, **kwargs)
