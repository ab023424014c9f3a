"""PBRL-ObjectNav-v0: find an instance of the goal category and call Done next to it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import register_env

from pbrl.envs.houses.categories import check_categories
from pbrl.envs.tasks import objectives as O
from pbrl.envs.tasks.navigation import DONE, HouseNavigationEnv

TASK_SUCCESS_REWARD = 10.0


@register_env("PBRL-ObjectNav-v0", max_episode_steps=None)
class ObjectNavEnv(HouseNavigationEnv):
    """**Task:** object-goal navigation (Sec. 3.1): the agent gets a goal category and must call
    ``Done`` while an instance of it is within ``success_distance`` (1 m) and visible.

    **Randomisations:** the house (drawn from the preset's split, changed every
    ``house_change_every`` episodes); the goal category (the least-sampled category present with
    p = 0.8, else uniform, as the release); the start cell (uniform over reachable cells from which
    a goal is reachable, not already at the goal) and heading (a multiple of 30 degrees); start
    horizon 30 degrees down; optional mirroring (image flipped, RotateLeft/Right swapped) and
    material randomisation.

    **Success:** ``Done`` with a goal instance visible within 1 m; the episode also ends on a failed
    ``Done`` and is truncated after ``max_steps`` (T = 500).

    **Sub-rewards (K = 5):** time efficiency, path efficiency, house exploration, object exploration,
    safety (DESIGN.md); task reward +10 on success. Metrics at episode end: success, SPL, distance to
    goal, episode length, collisions.
    """

    OBJECTIVES = O.OBJECTNAV_OBJECTIVES
    STATE_TASK_DIM = 4

    def __init__(self, *args, goal_categories: list[str] | None = None, least_sampled_probability: float = 0.8, **kwargs):
        self._goal_filter = None
        self.least_sampled_probability = least_sampled_probability
        if goal_categories is not None:
            from pbrl.envs.houses.presets import get_preset

            check_categories(goal_categories, get_preset(kwargs.get("house_preset", "procthor")).target_categories)
            self._goal_filter = list(goal_categories)
        super().__init__(*args, **kwargs)

    # ------------------------------------------------------------------ state
    def _alloc_task_state(self):
        n, d = self.num_envs, self.device
        h, w = self.ht.reachable.shape[1:]
        self.goal = torch.zeros(n, dtype=torch.long, device=d)
        self.goal_field = torch.full((n, h, w), float("inf"), device=d)
        self.d_best = torch.zeros(n, device=d)
        self.d_prev = torch.zeros(n, device=d)
        self.shortest_path = torch.zeros(n, device=d)

    def _sample_episode(self, i, house, rng, options):
        present = [c for c in house.present_target_categories() if self._goal_filter is None or c in self._goal_filter]
        if "goal_category" in options:
            check_categories([options["goal_category"]], self.target_categories)
            if options["goal_category"] not in present:
                raise ValueError(f"goal category {options['goal_category']!r} has no reachable instance in house "
                                 f"{house.preset}/{house.seed}; present: {present}")
            category = options["goal_category"]
        elif not present:
            raise ValueError(f"house {house.preset}/{house.seed} has no instance of the goal categories {self._goal_filter}")
        elif rng.rand() < self.least_sampled_probability:
            least = min(self._category_counts.get(c, 0) for c in present)
            ties = [c for c in present if self._category_counts.get(c, 0) == least]
            category = ties[int(rng.randint(len(ties)))]
        else:
            category = present[int(rng.randint(len(present)))]
        self._category_counts[category] = self._category_counts.get(category, 0) + 1
        field = self._field_cache.to_category(house, category, self.success_distance)
        ok = np.argwhere(np.isfinite(field) & (field > 0))
        if len(ok) == 0:  # every reachable cell already sees a goal within the success distance (a tiny room)
            ok = np.argwhere(np.isfinite(field))
        if len(ok) == 0:
            raise RuntimeError(f"house {house.preset}/{house.seed}: no reachable start cell for {category}")
        if "start_position" in options:
            start = np.asarray(options["start_position"], np.float64)
            if not house.grid.is_reachable(start):
                raise ValueError(f"start_position {start.tolist()} is not a reachable position")
        else:
            start = house.grid.cell_to_world(ok[int(rng.randint(len(ok)))])
        h, w = field.shape
        self.goal_field[i] = float("inf")
        self.goal_field[i, :h, :w] = torch.as_tensor(field, device=self.device)
        self.goal[i] = self.target_categories.index(category)
        heading = int(options["start_heading"]) if "start_heading" in options else self._random_heading(rng)
        return start, heading

    def _reset_task_state(self, idx):
        d = self._goal_distance()
        self.d_best[idx] = d[idx]
        self.d_prev[idx] = d[idx]
        self.shortest_path[idx] = self.ht.lookup(self.goal_field, self.pos[:, None], float("inf"))[idx, 0]

    # ------------------------------------------------------------------ per-step quantities
    def _goal_mask(self) -> torch.Tensor:
        return self.ht.obj_valid & (self.ht.obj_category == self.goal[:, None])

    def _goal_distance(self) -> torch.Tensor:
        """The distance that path efficiency rewards shrinking: geodesic (to the goal region) or
        Euclidean (3-D camera -> nearest goal box centre, the release)."""
        if self.obj_cfg.path_distance == "geodesic":
            return self.ht.lookup(self.goal_field, self.pos[:, None], float("inf"))[:, 0]
        centre = (self.ht.obj_lo + self.ht.obj_hi) / 2
        cam = torch.cat([self.pos, torch.full_like(self.pos[:, :1], self.camera_height)], -1)
        d = torch.linalg.norm(centre - cam[:, None], dim=-1)
        return torch.where(self._goal_mask(), d, torch.full_like(d, float("inf"))).min(-1).values

    def goal_visible(self) -> torch.Tensor:
        return (self.visible & self._goal_mask() & (self.ht.box_distance(self.pos) <= self.success_distance)).any(-1)

    def _after_reset_observation(self, idx):
        self.ever_saw_goal[idx] |= self.goal_visible()[idx]

    def _task_step(self, a, prev):
        cfg, n = self.obj_cfg, self.num_envs
        newly_visited = self._mark_visited()
        d = self._goal_distance()
        r_path = O.path_efficiency(cfg, self.d_best, self.d_prev, d)
        self.d_best = torch.minimum(self.d_best, d)
        self.d_prev = d
        target_any = self.ht.obj_category >= 0
        new_visible = self.visible & ~self.seen & target_any
        self.seen |= self.visible
        goal_seen = self.goal_visible()
        r_house = O.house_exploration(cfg, newly_visited, self.ever_saw_goal)
        self.ever_saw_goal |= (self.visible & self._goal_mask()).any(-1)
        r_obj = O.object_exploration(cfg, new_visible.sum(-1), self.n_total_targets)
        near_goal = ((self.ht.box_distance(self.pos) <= cfg.safety_target_radius) & self._goal_mask()).any(-1)
        r_safe = O.safety(cfg, self.unreachable_in_window(), active=~near_goal)
        sub = torch.stack([O.time_efficiency(cfg, n, self.device), r_path, r_house, r_obj, r_safe], -1)
        success = (a == DONE) & goal_seen
        task = success.float() * TASK_SUCCESS_REWARD
        return sub, task, success

    def _episode_metrics(self, success):
        d_end = self.ht.lookup(self.goal_field, self.pos[:, None], float("inf"))[:, 0]
        lmin = self.shortest_path
        spl = success.float() * lmin / torch.maximum(self.path_length, lmin).clamp(min=1e-6)
        return {"spl": spl, "distance_to_goal": d_end, "episode_length": self._elapsed_steps.clone().float(),
                "shortest_path_length": lmin}

    # ------------------------------------------------------------------ observations
    def _task_obs(self):
        return {"goal": self.goal.clone()}

    def _task_observation_spaces(self):
        return {"goal": gym.spaces.Discrete(len(self.target_categories))}

    def _state_task_part(self):
        """Geodesic distance to the goal region (/10), the downhill direction of the distance field in
        the agent's frame, and whether a goal instance is visible within 1 m."""
        ang = torch.arange(8, device=self.device, dtype=torch.float32) * (np.pi / 4)
        ring = torch.stack([torch.cos(ang), torch.sin(ang)], -1) * 0.25
        pts = self.pos[:, None, :] + ring[None]
        vals = self.ht.lookup(self.goal_field, pts, float("inf"))
        best = vals.argmin(-1)
        world = ring[best] / 0.25
        h = self.heading()
        c, s = torch.cos(h), torch.sin(h)
        local = torch.stack([c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1]], -1)
        d = self.ht.lookup(self.goal_field, self.pos[:, None], float("inf"))[:, 0]
        d = torch.where(torch.isfinite(d), d, torch.full_like(d, 50.0))
        return torch.cat([(d / 10)[:, None], local, self.goal_visible().float()[:, None]], -1)
