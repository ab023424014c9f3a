"""PBRL-ObjectNav-v0: find an instance of the goal category and call Done next to it.

``ObjectNavRules`` is the task (backend-free, batched torch); ``ObjectNavEnv`` is its ManiSkill/SAPIEN
env. The grid backend (``pbrl.envs.grid_env``) runs the same rules without rendering.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import register_env

from pbrl.envs.houses.categories import check_categories
from pbrl.envs.tasks import objectives as O
from pbrl.envs.tasks.house_tensors import pad_to
from pbrl.envs.tasks.navigation import HouseNavigationEnv
from pbrl.envs.tasks.rules import DONE, NavigationRules

TASK_SUCCESS_REWARD = 10.0


class ObjectNavRules(NavigationRules):
    """**Task:** object-goal navigation (Sec. 3.1): the agent gets a goal category and must call
    ``Done`` while an instance of it is within ``success_distance`` (1 m) and visible.

    **Randomisations:** the goal category (the least-sampled category present with p = 0.8, else
    uniform, as the release); the start cell (uniform over reachable cells from which a goal is
    reachable, not already at the goal) and heading (a multiple of 30 degrees); start horizon 30
    degrees down; optional mirroring. The backend draws the house.

    **Success:** ``Done`` with a goal instance visible within 1 m; the episode also ends on a failed
    ``Done`` and is truncated after ``max_steps`` (T = 500).

    **Sub-rewards (K = 5):** time efficiency, path efficiency, house exploration, object exploration,
    safety (``objectives.py``); task reward +10 on success. Metrics at episode end: success, SPL,
    distance to goal, episode length, collisions.
    """

    OBJECTIVES = O.OBJECTNAV_OBJECTIVES
    METRICS = ("success", "spl", "distance_to_goal", "episode_length", "collisions")
    STATE_TASK_DIM = 7
    GOAL_BEARING_DIM = 4  # objectives.goal_bearing: bearing (cos, sin), elevation, distance

    @classmethod
    def state_task_dim(cls, obj_cfg) -> int:
        return cls.STATE_TASK_DIM + (cls.GOAL_BEARING_DIM if obj_cfg.goal_bearing else 0)

    def __init__(
        self, *args, goal_categories: list[str] | None = None, least_sampled_probability: float = 0.8, **kwargs
    ):
        super().__init__(*args, **kwargs)
        if goal_categories is not None:
            check_categories(goal_categories, self.target_categories)
        self.goal_filter = None if goal_categories is None else list(goal_categories)
        self.least_sampled_probability = least_sampled_probability

    # ------------------------------------------------------------------ state
    def _alloc_task_state(self):
        n, d = self.num_envs, self.device
        self.goal = torch.zeros(n, dtype=torch.long, device=d)
        self._goal_mask, self._goal_mask_key = None, None  # goal_mask()'s cache
        self.goal_field = torch.full((n, 1, 1), float("inf"), device=d)
        # objectives.safety_potential: the least safety penalty left on the way to the goal, per pose
        self.safety_cost = torch.full((n, 1, 1, 1), float("inf"), device=d)  # [N, headings, H, W]
        self.d_best = torch.zeros(n, device=d)
        self.d_prev = torch.zeros(n, device=d)
        self.shortest_path = torch.zeros(n, device=d)
        # per counted object, its geodesic field on the 0.25 m exploration raster (objectives.object_distance)
        self.object_fields = torch.full((n, 1, 1, 1), float("inf"), device=d)
        self._ring9 = torch.cat([torch.zeros(1, 2), _RING]).to(d)[None]  # [1, 9, 2]: the agent, then the ring

    def set_house(self, i, house, seg_ids=None):
        super().set_house(i, house, seg_ids)
        if self.obj_cfg.object_distance != "geodesic":
            return
        counted = self.explored_objects()[i, : len(house.objects)].cpu().numpy()
        cell = self.obj_cfg.house_explore_cell
        fields = self.field_cache.to_instances(house, counted, self.success_distance, cell)
        k, h, w = fields.shape
        shape = (self.num_envs, self.seen.shape[1], *self.visited.shape[1:])
        self.object_fields = pad_to(self.object_fields, shape, float("inf"))
        self.object_fields[i] = float("inf")
        self.object_fields[i, :k, :h, :w] = torch.as_tensor(fields, device=self.device)

    def _pad_task_rasters(self, h, w):
        self.goal_field = pad_to(self.goal_field, (self.num_envs, h, w), float("inf"))
        if self.obj_cfg.safety_potential > 0:
            self.safety_cost = pad_to(self.safety_cost, (self.num_envs, self._headings, h, w), float("inf"))

    def _sample_episode(self, i, house, rng, options):
        present = [c for c in house.present_target_categories() if self.goal_filter is None or c in self.goal_filter]
        if "goal_category" in options:
            check_categories([options["goal_category"]], self.target_categories)
            if options["goal_category"] not in present:
                raise ValueError(
                    f"goal category {options['goal_category']!r} has no reachable instance in house "
                    f"{house.preset}/{house.seed}; present: {present}"
                )
            category = options["goal_category"]
        elif not present:
            raise ValueError(
                f"house {house.preset}/{house.seed} has no instance of the goal categories {self.goal_filter}"
            )
        elif rng.rand() < self.least_sampled_probability:
            least = min(self.category_counts.get(c, 0) for c in present)
            ties = [c for c in present if self.category_counts.get(c, 0) == least]
            category = ties[int(rng.randint(len(ties)))]
        else:
            category = present[int(rng.randint(len(present)))]
        self.category_counts[category] = self.category_counts.get(category, 0) + 1
        field, ok = self.field_cache.to_category_with_starts(house, category, self.success_distance)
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
        if self.obj_cfg.safety_potential > 0:
            cost = self.field_cache.to_category_safety_cost(
                house, category, self.success_distance, self.obj_cfg, self.step_size, self.rotate_deg
            )
            self.safety_cost[i] = float("inf")
            self.safety_cost[i, :, :h, :w] = torch.as_tensor(cost, device=self.device)
        heading = int(options["start_heading"]) if "start_heading" in options else self.random_heading(rng)
        return start, heading

    def _reset_task_state(self, idx):
        d = self._goal_distance()
        self.d_best[idx] = d[idx]
        self.d_prev[idx] = d[idx]
        self.shortest_path[idx] = self.at_agent(self.goal_field, float("inf"))[idx]

    # ------------------------------------------------------------------ per-step quantities
    def goal_mask(self) -> torch.Tensor:
        """bool [N, O]: the goal category's instances; computed once per episode goal and house."""
        key = (id(self.goal), self.goal._version, self.ht.generation)
        if self._goal_mask_key != key:
            self._goal_mask = self.ht.obj_valid & (self.ht.obj_category == self.goal[:, None])
            self._goal_mask_key = key
        return self._goal_mask

    def _goal_distance(self) -> torch.Tensor:
        """The distance that path efficiency rewards shrinking: geodesic (to the goal region) or
        Euclidean (3-D camera -> nearest goal box centre, the release)."""
        if self.obj_cfg.path_distance == "geodesic":
            return self.at_agent(self.goal_field, float("inf"))
        centre = self.ht.centres()
        cam = torch.cat([self.pos, torch.full_like(self.pos[:, :1], self.camera_height)], -1)
        d = torch.linalg.norm(centre - cam[:, None], dim=-1)
        return torch.where(self.goal_mask(), d, torch.full_like(d, float("inf"))).min(-1).values

    def goal_visible(self) -> torch.Tensor:
        return (self.visible & self._goal_near()).any(-1)

    def _goal_near(self) -> torch.Tensor:
        """bool [N, O]: goal instances within the success distance of the agent (pose only, cached)."""
        c = self._pose_cache()
        if "goal_near" not in c:
            c["goal_near"] = self.goal_mask() & (self.agent_box_distance() <= self.success_distance)
        return c["goal_near"]

    def _after_reset_observation(self, idx):
        self.ever_saw_goal[idx] |= self.goal_visible()[idx]

    def _task_step_pose(self, a):
        """Time, path efficiency and safety, and the visit of the new 0.25 m cell: the pose alone."""
        cfg, n = self.obj_cfg, self.num_envs
        newly_visited = self._mark_visited()
        d = self._goal_distance()
        r_path = O.path_efficiency(cfg, self.d_best, self.d_prev, d)
        self.d_best = torch.minimum(self.d_best, d)
        self.d_prev = d
        near_goal = ((self.agent_box_distance() <= cfg.safety_target_radius) & self.goal_mask()).any(-1)
        r_safe = O.safety(cfg, self.unreachable_in_window(), active=~near_goal)
        self._goal_near()  # for goal_visible once visibility is known
        lmin = self.shortest_path
        return {
            "newly_visited": newly_visited,
            "time": O.time_efficiency(cfg, n, self.device),
            "path": r_path,
            "safety": r_safe,
            # the episode metrics' pose parts: SPL is success times this
            "distance_to_goal": self.at_agent(self.goal_field, float("inf")),
            "spl_if_success": lmin / torch.maximum(self.path_length, lmin).clamp(min=1e-6),
        }

    def _task_step(self, a, pose):
        cfg = self.obj_cfg
        new_visible = self.visible & ~self.seen & self.explored_objects()
        self.seen |= self.visible
        goal_seen = self.goal_visible()
        r_house = O.house_exploration(cfg, pose["newly_visited"], self.ever_saw_goal)
        self.ever_saw_goal |= (self.visible & self.goal_mask()).any(-1)
        r_obj = O.object_exploration(cfg, new_visible.sum(-1), self.n_explored_objects)
        sub = torch.stack([pose["time"], pose["path"], r_house, r_obj, pose["safety"]], -1)
        success = (a == DONE) & goal_seen
        task = success.float() * TASK_SUCCESS_REWARD
        return sub, task, success

    def _episode_metrics(self, success, pose):
        return {
            "spl": success.float() * pose["spl_if_success"],
            "distance_to_goal": pose["distance_to_goal"],
            "episode_length": self.elapsed.float(),
            "shortest_path_length": self.shortest_path,
        }

    # ------------------------------------------------------------------ unseen instances
    def object_distances(self) -> torch.Tensor:
        """float [N, O, 9] (``objectives.object_distance: geodesic``): each object's geodesic distance to
        the cells that see it, from the agent's 0.25 m cell (column 0) and from the cells of the 8 points
        0.25 m around it (columns 1-8, ``_RING``); inf for objects not counted or out of reach."""
        c = self._pose_cache()
        if "objects" not in c:
            n, o, h, w = self.object_fields.shape  # padded like ``visited``: the same flat cells
            flat = self.explore_cells(self.pos[:, None, :] + self._ring9)[:, None, :].expand(n, o, -1)
            c["objects"] = self.object_fields.view(n, o, h * w).gather(2, flat)
        return c["objects"]

    # ------------------------------------------------------------------ reward shaping
    def has_potential(self):
        return self.obj_cfg.object_potential > 0 or self.obj_cfg.safety_potential > 0

    def potentials(self):
        """Object exploration's Φ (``objectives.object_potential``) and safety's
        (``objectives.safety_potential``) in their columns, zeros elsewhere."""
        out = super().potentials()
        if self.obj_cfg.safety_potential > 0:
            n, k, h, w = self.safety_cost.shape
            flat, inside = self.ht.flat_index(self.pos[:, None], h, w)
            pose = self.heading_idx * (h * w) + flat[:, 0]
            cost = torch.where(inside[:, 0], self.safety_cost.view(n, -1).gather(1, pose[:, None])[:, 0], float("inf"))
            out[:, self.OBJECTIVES.index("safety")] = O.safety_potential(self.obj_cfg, cost)
        if self.obj_cfg.object_potential > 0:
            unseen = self.explored_objects() & ~self.seen
            k = self.OBJECTIVES.index("object_exploration")
            d = (
                self.agent_box_distance()
                if self.obj_cfg.object_distance == "euclidean"
                else self.object_distances()[..., 0]
            )
            out[:, k] = O.object_potential(self.obj_cfg, d, unseen, self.n_explored_objects)
        return out

    # ------------------------------------------------------------------ observations
    def task_obs(self):
        return {"goal": self.goal.clone()}

    def _state_task_part(self):
        """Geodesic distance to the goal region (/10), the downhill direction of the distance field in
        the agent's frame, whether a goal instance is visible within 1 m, and the direction (agent
        frame) and distance (/10) of the nearest target instance not yet seen (object exploration)."""
        ring = self._ring9[0, 1:]
        pts = self.pos[:, None, :] + ring[None]
        vals = self.ht.lookup(self.goal_field, pts, float("inf"))
        world = ring[vals.argmin(-1)] / 0.25
        d = self.at_agent(self.goal_field, float("inf"))
        d = torch.where(torch.isfinite(d), d, torch.full_like(d, 50.0))
        geodesic = self.obj_cfg.object_distance == "geodesic"
        v, dn = self._nearest_unseen_geodesic() if geodesic else self._nearest_unseen_euclidean()
        parts = [
            (d / 10)[:, None],
            self._to_agent_frame(world),
            self.goal_visible().float()[:, None],
            self._to_agent_frame(v),
            (dn / 10)[:, None],
        ]
        if self.obj_cfg.goal_bearing:
            parts.append(self._goal_bearing())
        return torch.cat(parts, -1)

    def _goal_bearing(self) -> torch.Tensor:
        """[N, 4] (``objectives.goal_bearing``): the nearest goal instance (by footprint distance) seen
        from the camera: the horizontal direction to its box centre in the agent's frame (unit), the
        angle of that centre below the camera's current horizon (degrees / 60: 0 when the camera points
        at it, > 0 when it must look down), and the footprint distance (/10)."""
        box = torch.where(self.goal_mask(), self.agent_box_distance(), torch.full_like(self.agent_box_distance(), 1e3))
        near = box.argmin(-1)
        rows = torch.arange(self.num_envs, device=self.device)
        centre = self.ht.centres()[rows, near]
        v = centre[:, :2] - self.pos
        flat = v.norm(dim=-1)
        direction = v / flat.clamp(min=1e-6)[:, None]
        below = torch.rad2deg(torch.atan2(self.camera_height - centre[:, 2], flat))
        return torch.cat(
            [self._to_agent_frame(direction), ((below - self.horizon) / 60)[:, None], (box[rows, near] / 10)[:, None]],
            -1,
        )

    def _nearest_unseen_euclidean(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The direction (world, unit; zeros when none is left) to the centre of the nearest counted
        instance not yet seen, and the distance to its footprint (0 when none is left) [N]."""
        centre = self.ht.centres()[..., :2]
        dist = torch.where(
            self.explored_objects() & ~self.seen,
            self.agent_box_distance(),
            torch.full_like(self.seen, 1e3, dtype=torch.float32),
        )
        near = dist.argmin(-1)
        v = centre[torch.arange(self.num_envs, device=self.device), near] - self.pos
        dn = dist.gather(1, near[:, None])[:, 0]
        any_left = dn < 1e3
        v = torch.where(any_left[:, None], v / v.norm(dim=-1, keepdim=True).clamp(min=1e-6), torch.zeros_like(v))
        return v, torch.where(any_left, dn, torch.zeros_like(dn))

    def _nearest_unseen_geodesic(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The downhill direction (world, unit; zeros when none is left) of the geodesic distance to the
        nearest counted instance not yet seen, and that distance (0 when none is left) [N]."""
        unseen = (self.explored_objects() & ~self.seen)[..., None]
        d = torch.where(unseen, self.object_distances(), torch.full_like(self.object_distances(), float("inf")))
        d = d.min(1).values  # [N, 9]: the nearest unseen instance's distance here and around
        here, ring = d[:, 0], d[:, 1:]
        left = torch.isfinite(here)
        v = torch.where(left[:, None], self._ring9[0, 1:][ring.argmin(-1)] / 0.25, torch.zeros_like(self.pos))
        return v, torch.where(left, here, torch.zeros_like(here))

    def _to_agent_frame(self, v: torch.Tensor) -> torch.Tensor:
        h = self.heading()
        c, s = torch.cos(h), torch.sin(h)
        return torch.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], -1)


_RING = (
    torch.stack([torch.cos(torch.arange(8) * (np.pi / 4)), torch.sin(torch.arange(8) * (np.pi / 4))], -1).float() * 0.25
)  # the 8 points 0.25 m around the agent whose distances give a downhill direction


@register_env("PBRL-ObjectNav-v0", max_episode_steps=None)
class ObjectNavEnv(HouseNavigationEnv):
    """ObjectNav (``ObjectNavRules``) in a ManiSkill scene: the house is rendered by SAPIEN and a goal
    instance is visible when enough of its pixels are in the segmentation image. The house is drawn
    from the preset's split and changes every ``house_change_every`` episodes; material
    randomisation is optional."""

    RULES = ObjectNavRules
    OBJECTIVES = ObjectNavRules.OBJECTIVES

    def __init__(
        self, *args, goal_categories: list[str] | None = None, least_sampled_probability: float = 0.8, **kwargs
    ):
        self._task_kwargs = dict(goal_categories=goal_categories, least_sampled_probability=least_sampled_probability)
        super().__init__(*args, **kwargs)

    def _task_observation_spaces(self):
        return {"goal": gym.spaces.Discrete(len(self.target_categories))}
