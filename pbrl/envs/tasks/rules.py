"""The rules of house navigation, batched torch over N envs, independent of any simulator.

One implementation serves both backends: the ManiSkill/SAPIEN env (rendered camera, visibility from
the segmentation image) and the render-free grid env (visibility from geometry). A backend owns
the houses' sources, the random streams and the observation of visibility; the rules own the
agent's state and everything the paper defines on it:

- kinematics: ``MoveAhead`` 0.25 m (blocked where the agent's path leaves the reachable cells: a
  collision), ``Rotate*`` 30 degrees (swapped in a mirrored episode), ``Look*`` 30 degrees, clamped;
- the per-step sub-rewards (``objectives.py``), the task reward, success and the episode metrics;
- the compact ``state`` observation (pose, task part, egocentric patches).

A step is ``apply_action`` → the backend observes visibility at the new pose → ``step_rewards``.
The part of a step that needs the new pose but not visibility (``step_pose``) may run first, while
a rendered backend's frame renders; ``step_rewards`` runs it itself otherwise.
Each env changes house on its own (``set_house``); padded rasters grow when a larger house arrives.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pbrl.envs.houses.house import House
from pbrl.envs.tasks import objectives as O
from pbrl.envs.tasks.house_tensors import DistanceFieldCache, HouseTensors, pad_to

ACTIONS = ("MoveAhead", "RotateRight", "RotateLeft", "Done", "LookUp", "LookDown")
MOVE_AHEAD, ROTATE_RIGHT, ROTATE_LEFT, DONE, LOOK_UP, LOOK_DOWN = range(6)


def uniform_reward(sub_rewards: torch.Tensor, task_reward: torch.Tensor) -> torch.Tensor:
    """The scalar reward of a step before any weighting is chosen: task reward + the sub-rewards [N, K]
    under uniform w (both backends; a RewardWeightTransform overwrites it with its own w)."""
    return task_reward + sub_rewards.sum(-1) / sub_rewards.shape[-1]


class NavigationRules:
    """Agent state and task rules over ``num_envs`` envs (a task subclass adds its own)."""

    OBJECTIVES: tuple[str, ...] = ()
    #: the episode metrics a step reports (valid where the episode ended; docs/objectives_and_metrics.md)
    METRICS: tuple[str, ...] = ()
    STATE_TASK_DIM = 0

    def __init__(
        self,
        num_envs: int,
        device,
        *,
        target_categories,
        max_steps: int = 500,
        step_size: float = 0.25,
        rotate_degrees: float = 30.0,
        look_degrees: float = 30.0,
        horizon_limits: tuple[float, float] = (-30.0, 60.0),
        start_horizon: float = 30.0,
        camera_height: float = 0.87,
        fov_degrees: float = 63.453,
        visibility_distance: float = 1.0,
        success_distance: float = 1.0,
        objectives: O.ObjectiveConfig | dict | None = None,
        mirror_probability: float = 0.0,
        grid_resolution: float = 0.05,
    ):
        self.num_envs, self.device = int(num_envs), torch.device(device)
        self.target_categories = list(target_categories)
        self.max_episode_steps = int(max_steps)
        self.step_size, self.rotate_deg, self.look_deg = step_size, rotate_degrees, look_degrees
        self.horizon_limits, self.start_horizon = tuple(horizon_limits), start_horizon
        self.camera_height, self.fov_degrees = camera_height, fov_degrees
        self.visibility_distance, self.success_distance = visibility_distance, success_distance
        if isinstance(objectives, O.ObjectiveConfig):
            objectives.validate()
            self.obj_cfg = objectives
        else:
            self.obj_cfg = O.ObjectiveConfig.from_dict(objectives)
        self._every_object = self.obj_cfg.object_exploration_objects == "all"  # object exploration's count
        self.mirror_probability = mirror_probability
        self.field_cache = DistanceFieldCache()
        self.category_counts: dict[str, int] = {}
        self.houses: list[House | None] = [None] * self.num_envs
        self.ht = HouseTensors.empty(self.num_envs, grid_resolution, self.target_categories, self.device)
        self._safety_offsets = O.safety_offsets(self.obj_cfg, self.device)
        self._patch_local = _egocentric_grid(self.obj_cfg.safety_window, self.obj_cfg.safety_cell, self.device)
        self._kinematics_tables(grid_resolution)
        self._alloc_state()

    # ================================================================== state
    def _alloc_state(self):
        n, d = self.num_envs, self.device
        z = lambda *s, dtype=torch.float32: torch.zeros(*s, dtype=dtype, device=d)  # noqa: E731
        self.pos, self.start_pos = z(n, 2), z(n, 2)
        self.heading_idx = z(n, dtype=torch.long)
        self.horizon = z(n)
        self.mirrored = z(n, dtype=torch.bool)
        self.elapsed = z(n, dtype=torch.long)
        self.path_length, self.collisions = z(n), z(n, dtype=torch.long)
        self.blocked = z(n, dtype=torch.bool)  # the last action was a MoveAhead that did not move
        self.visited = z(n, 1, 1, dtype=torch.bool)
        self.target_cells = torch.full((n, 1, 1), -1, dtype=torch.long, device=d)  # target slot per 0.25 m cell
        self.visited_extent = z(n, 2, dtype=torch.long)
        self.seen = z(n, 1, dtype=torch.bool)
        self.visible = z(n, 1, dtype=torch.bool)
        self.ever_saw_goal = z(n, dtype=torch.bool)
        self.episode_done = z(n, dtype=torch.bool)
        self.n_explored_objects = z(n, dtype=torch.long)
        self._pose: dict = {}  # per-pose quantities (``_pose_cache``)
        self._pose_step = None  # ``step_pose``'s result until ``step_rewards`` reads it
        self._alloc_task_state()

    def _alloc_task_state(self):
        """Task state tensors [N, ...]; rasters [N, H, W] go in ``_pad_task_rasters``."""

    def _pad_task_rasters(self, h: int, w: int):
        """Grow the task's [N, H, W] rasters to the house tensors' padded size."""

    def set_house(self, i: int, house: House, seg_ids: list[int] | None = None) -> None:
        """Env ``i`` now lives in ``house`` (its next episode starts there)."""
        self.ht.set_house(i, house, seg_ids)
        self.houses[i] = house
        n, (h, w) = self.num_envs, self.ht.reachable.shape[1:]
        self._pad_task_rasters(h, w)
        res = self.obj_cfg.house_explore_cell
        vh, vw = int(math.ceil(house.depth / res)), int(math.ceil(house.width / res))
        shape = (n, max(vh, self.visited.shape[1]), max(vw, self.visited.shape[2]))
        self.visited = pad_to(self.visited, shape, False)
        self.visited_extent[i] = torch.tensor([vh, vw], device=self.device)
        self.target_cells = pad_to(self.target_cells, shape, -1)
        self.target_cells[i] = -1
        self.target_cells[i, :vh, :vw] = torch.as_tensor(
            _target_raster(house, None if self._every_object else self.target_categories, res, vh, vw),
            device=self.device,
        )
        o = self.ht.obj_valid.shape[1]
        self.seen, self.visible = pad_to(self.seen, (n, o), False), pad_to(self.visible, (n, o), False)
        self.n_explored_objects[i] = int((self.explored_objects()[i]).sum())

    # ================================================================== episodes
    def initialize_episodes(self, env_idx: list[int], rngs: list, options: dict) -> None:
        """Start an episode in each env of ``env_idx`` (python loop over the envs that reset, not per
        step); ``rngs[i]`` is env i's ``numpy.random.RandomState``. Visibility is observed afterwards."""
        for i in env_idx:
            rng = rngs[i]
            start_xy, heading = self._sample_episode(i, self.houses[i], rng, options)
            self.pos[i] = torch.as_tensor(np.asarray(start_xy, np.float32), device=self.device)
            self.heading_idx[i] = int(heading)
            self.mirrored[i] = bool(rng.rand() < self.mirror_probability)
        idx = torch.as_tensor(env_idx, dtype=torch.long, device=self.device)
        self.start_pos[idx] = self.pos[idx]
        self.horizon[idx] = self.start_horizon
        for t in (self.path_length, self.collisions, self.elapsed):
            t[idx] = 0
        for t in (self.visited, self.seen, self.visible, self.ever_saw_goal, self.episode_done, self.blocked):
            t[idx] = False
        self._mark_visited(idx)
        self._reset_task_state(idx)

    def observe_reset(self, idx: torch.Tensor, visible: torch.Tensor) -> None:
        """The first observation of the episodes in ``idx``: objects visible at the start are pre-marked."""
        self.visible[idx] = visible[idx]
        self.seen[idx] |= visible[idx]
        self._after_reset_observation(idx)

    def _sample_episode(self, i: int, house: House, rng, options) -> tuple[np.ndarray, int]:
        raise NotImplementedError

    def _reset_task_state(self, idx: torch.Tensor):
        pass

    def _after_reset_observation(self, idx: torch.Tensor):
        pass

    def random_heading(self, rng) -> int:
        return int(rng.randint(int(round(360 / self.rotate_deg))))

    # ================================================================== kinematics
    def heading(self) -> torch.Tensor:
        return self.heading_idx.float() * math.radians(self.rotate_deg)

    def _kinematics_tables(self, grid_resolution: float) -> None:
        """What an action does, per action and per heading index, computed once: the heading change,
        the horizon change, and the points a MoveAhead checks (every half grid cell along the step)."""
        d = self.device
        self._headings = int(round(360 / self.rotate_deg))
        self._turn = torch.zeros(len(ACTIONS), dtype=torch.long, device=d)
        self._turn[ROTATE_LEFT], self._turn[ROTATE_RIGHT] = 1, -1
        self._look = torch.zeros(len(ACTIONS), device=d)
        self._look[LOOK_DOWN], self._look[LOOK_UP] = self.look_deg, -self.look_deg
        h = torch.arange(self._headings, device=d).float() * math.radians(self.rotate_deg)
        self._step_delta = torch.stack([torch.cos(h), torch.sin(h)], -1) * self.step_size  # [headings, 2]
        n_samples = max(int(math.ceil(self.step_size / (grid_resolution * 0.5))), 2)
        t = torch.linspace(0, 1, n_samples + 1, device=d)[1:]
        self._move_points = t[None, :, None] * self._step_delta[:, None, :]  # [headings, samples, 2]

    def apply_action(self, a: torch.Tensor) -> torch.Tensor:
        """Move / turn / look; returns the bool mask of blocked MoveAheads (collisions)."""
        if self.episode_done.any():
            done_envs = self.episode_done.nonzero().flatten().tolist()
            raise RuntimeError(f"env(s) {done_envs} finished their episode; call reset() (with options env_idx) first")
        self._pose_step = None  # a step_pose of an earlier pose is never read
        turn = self._turn[a]
        turn = torch.where(self.mirrored, -turn, turn)  # a mirrored episode swaps left and right
        self.heading_idx = (self.heading_idx + turn) % self._headings
        self.horizon = (self.horizon + self._look[a]).clamp(*self.horizon_limits)
        move = a == MOVE_AHEAD
        delta = self._step_delta[self.heading_idx]
        pts = self.pos[:, None, :] + self._move_points[self.heading_idx]
        free = self.ht.lookup(self.ht.reachable, pts, False).all(-1)
        ok = move & free
        self.pos = torch.where(ok[:, None], self.pos + delta, self.pos)
        self.path_length = self.path_length + ok.float() * self.step_size
        blocked = move & ~free
        self.blocked = blocked
        self.collisions = self.collisions + blocked.long()
        self.elapsed = self.elapsed + 1
        return blocked

    def explored_objects(self) -> torch.Tensor:
        """bool [N, O]: the objects object exploration counts (target instances, or every object)."""
        return self.ht.obj_valid if self._every_object else self.ht.is_target

    # ================================================================== per-pose quantities
    def _pose_cache(self) -> dict:
        """What several rules read at the same pose in one step, computed once per pose: valid while
        ``pos`` is the same tensor, unmodified in place, and no env changed house."""
        key = (self.pos._version, self.ht.generation)
        c = self._pose
        if c.get("pos") is not self.pos or c.get("key") != key:
            c.clear()
            c["pos"], c["key"] = self.pos, key  # holding pos keeps its identity from being reused
        return c

    def agent_box_distance(self) -> torch.Tensor:
        """2-D distance [N, O] from each agent to each object footprint (``HouseTensors.box_distance``)."""
        c = self._pose_cache()
        if "box" not in c:
            c["box"] = self.ht.box_distance(self.pos)
        return c["box"]

    def at_agent(self, raster: torch.Tensor, outside) -> torch.Tensor:
        """``raster`` [N, H, W] at each agent's position [N] (``HouseTensors.lookup`` at ``pos``)."""
        c = self._pose_cache()
        n, h, w = raster.shape
        if ("cell", h, w) not in c:
            c["cell", h, w] = self.ht.flat_index(self.pos[:, None], h, w)
        flat, inside = c["cell", h, w]
        return self.ht.gather_flat(raster, flat, inside, outside)[:, 0]

    def explore_cells(self, xy: torch.Tensor) -> torch.Tensor:
        """long [N, P]: the 0.25 m exploration cells of points xy [N, P, 2] (clamped into the house), as
        flat indices into the rasters of ``visited``'s padded shape [N, H*W]."""
        res = self.obj_cfg.house_explore_cell
        last = self.visited_extent[:, None, :] - 1
        rc = torch.minimum((xy.flip(-1) / res).long().clamp(min=0), last).clamp(min=0)
        return rc[..., 0] * self.visited.shape[2] + rc[..., 1]

    def _visited_cell(self) -> torch.Tensor:
        """long [N]: the agent's 0.25 m exploration cell, as a flat index into ``visited`` [N, H*W]."""
        return self.explore_cells(self.pos[:, None])[:, 0]

    def _mark_visited(self, idx: torch.Tensor | None = None) -> torch.Tensor:
        """Mark the current 0.25 m exploration cell; returns bool [N] 'first visit'."""
        flat = self._visited_cell()[:, None]
        visited = self.visited.view(self.num_envs, -1)
        new = ~visited.gather(1, flat)[:, 0]
        if idx is not None:
            mask = torch.zeros_like(new)
            mask[idx] = True
            new = new & mask
            visited[new, flat[new, 0]] = True
        else:
            visited.scatter_(1, flat, True)  # marking a visited cell again changes nothing
        return new

    def unreachable_in_window(self) -> torch.Tensor:
        """Unreachable cells in the 13x13 safety window around the agent (beyond the house counts)."""
        pts = self.pos[:, None, :] + self._safety_offsets[None]
        return (~self.ht.lookup(self.ht.reachable, pts, False)).sum(-1)

    # ================================================================== step
    def step_pose(self, a: torch.Tensor) -> None:
        """The part of a step's rewards that depends on the new pose but not on what is visible (the
        task's ``_task_step_pose``). A rendered env calls it between submitting the frame and reading
        it back, so that it runs while the frame renders; ``step_rewards`` calls it when nobody did."""
        self._pose_step = self._task_step_pose(a)

    def step_rewards(self, a: torch.Tensor, visible: torch.Tensor) -> dict:
        """The rest of a step once visibility at the new pose is known: sub-rewards [N, K], task
        reward, success, termination, and the episode metrics where an episode ended."""
        if self._pose_step is None:
            self.step_pose(a)
        pose, self._pose_step = self._pose_step, None
        self.visible = visible
        sub, task_reward, success = self._task_step(a, pose)
        terminated = a == DONE
        truncated = (self.elapsed >= self.max_episode_steps) & ~terminated
        self.episode_done = terminated | truncated
        out = {
            "sub_rewards": sub,
            "task_reward": task_reward,
            "success": success,
            "terminated": terminated,
            "truncated": truncated,
        }
        out.update(self._episode_metrics(success, pose))
        out["collisions"] = self.collisions.clone()
        return out

    def _task_step_pose(self, a: torch.Tensor) -> dict:
        """What ``_task_step`` needs that depends on the pose only (no visibility): its rewards' pose
        terms, with the state they update."""
        raise NotImplementedError

    def _task_step(self, a: torch.Tensor, pose: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sub-rewards [N, K], task reward and success from ``pose`` (``_task_step_pose``) and ``visible``."""
        raise NotImplementedError

    def _episode_metrics(self, success: torch.Tensor, pose: dict) -> dict:
        """The episode metrics at this step from ``success`` and ``pose`` (``_task_step_pose``'s output,
        which computes their pose-only parts while a rendered env's frame renders)."""
        raise NotImplementedError

    # ================================================================== observation
    def task_obs(self) -> dict:
        return {}

    def egocentric_points(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """[N, W*W, 2] world xy of the egocentric patch cells (the patch as [W, W]: forward = +column,
        left = +row); ``envs`` (long [k]): those envs' only."""
        e = slice(None) if envs is None else envs
        h = self.heading()[e]
        c, s = torch.cos(h)[:, None], torch.sin(h)[:, None]
        lx, ly = self._patch_local[None, :, 0], self._patch_local[None, :, 1]
        world = torch.stack([c * lx - s * ly, s * lx + c * ly], -1)
        return self.pos[e][:, None, :] + world

    def state_obs(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """Compact state: pose, heading, horizon, time, task part, then egocentric patches (13x13 at
        0.25 m, agent-aligned): reachable, visited, unseen target instances, seen target instances;
        last, whether the last action was a blocked MoveAhead (after one, every other entry is what it
        was, so without it a policy cannot tell that it is pushing into a wall).
        ``envs`` (long [k]): only those envs' rows [k, D] (the new episodes of a partial reset)."""
        e = slice(None) if envs is None else envs
        h = self.heading()[e]
        pts = self.egocentric_points(envs)
        reach = self.ht.lookup(self.ht.reachable, pts, False, envs).float()
        res = self.obj_cfg.house_explore_cell
        r, c = torch.floor(pts[..., 1] / res).long(), torch.floor(pts[..., 0] / res).long()
        ext = self.visited_extent[e][:, None, :]
        inside = (r >= 0) & (c >= 0) & (r < ext[..., 0]) & (c < ext[..., 1])
        env = (torch.arange(self.num_envs, device=self.device) if envs is None else envs)[:, None].expand_as(r)
        r, c = r.clamp(0, self.visited.shape[1] - 1), c.clamp(0, self.visited.shape[2] - 1)
        vis = (self.visited[env, r, c] & inside).float()
        slot = torch.where(inside, self.target_cells[env, r, c], -1)
        seen_slot = self.seen[e].gather(1, slot.clamp(min=0))
        unseen, seen = ((slot >= 0) & ~seen_slot).float(), ((slot >= 0) & seen_slot).float()
        base = torch.stack(
            [
                self.pos[e, 0] / 10,
                self.pos[e, 1] / 10,
                torch.cos(h),
                torch.sin(h),
                self.horizon[e] / 60,
                self.elapsed[e].float() / self.max_episode_steps,
            ],
            -1,
        )
        blocked = self.blocked[e].float()[:, None]
        return torch.cat([base, self._state_task_part()[e], reach, vis, unseen, seen, blocked], -1)

    def _state_task_part(self) -> torch.Tensor:
        return torch.zeros(self.num_envs, 0, device=self.device)

    @classmethod
    def state_task_dim(cls, obj_cfg) -> int:
        """Entries of the state's task part under the objectives config ``obj_cfg``."""
        return cls.STATE_TASK_DIM

    def state_dim(self) -> int:
        return state_dim(self.state_task_dim(self.obj_cfg), self.obj_cfg.safety_window)

    # ================================================================== reward shaping
    def has_potential(self) -> bool:
        """Whether the env emits ``potential`` (potential-based shaping of the training reward)."""
        return False

    def potentials(self) -> torch.Tensor:
        """float [N, K]: Φ_k of the current state per objective, for shaping ``γ Φ(s') − Φ(s)`` of the
        training reward (``pbrl.training.ppo.potential_shaping``); zeros where an objective has none."""
        return torch.zeros(self.num_envs, len(self.OBJECTIVES), device=self.device)


def _target_raster(house: House, target_categories, res: float, h: int, w: int) -> np.ndarray:
    """long [h, w]: the object slot of a target instance (``target_categories`` None: of any object) whose
    footprint overlaps each ``res`` cell (-1: none; where two overlap, the later one). Built once per
    house, read every step."""
    out = -np.ones((h, w), np.int64)
    cats = None if target_categories is None else set(target_categories)
    for k, ob in enumerate(house.objects):
        if cats is not None and ob.category not in cats:
            continue
        lo, hi = ob.bbox_min, ob.bbox_max
        r0, r1 = max(int(np.floor(lo[1] / res)), 0), min(int(np.floor(hi[1] / res)) + 1, h)
        c0, c1 = max(int(np.floor(lo[0] / res)), 0), min(int(np.floor(hi[0] / res)) + 1, w)
        out[r0:r1, c0:c1] = k
    return out


def state_dim(task_dim: int, window: int) -> int:
    """Entries of ``state_obs``: 6 pose and time, the task part, 4 patches of window², the blocked flag."""
    return 6 + task_dim + 4 * window**2 + 1


def _egocentric_grid(window: int, cell: float, device) -> torch.Tensor:
    half = window // 2
    k = torch.arange(-half, half + 1, device=device, dtype=torch.float32) * cell
    gx, gy = torch.meshgrid(k, k, indexing="xy")  # gx: forward, gy: left
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)


def parse_actions(action, num_envs: int, device) -> torch.Tensor:
    """Integer actions 0..5, one per env, as a long tensor [N]; a clear error otherwise."""
    if action is None:
        raise ValueError("action is None; expected an integer in 0..5 per env")
    a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action, device=device)
    if a.is_floating_point() and not torch.all(a == torch.round(a)):
        raise ValueError(f"actions must be integers 0..5 ({', '.join(ACTIONS)}), got {a.tolist()}")
    a = a.long().reshape(-1)
    if a.numel() != num_envs:
        raise ValueError(f"expected {num_envs} action(s), got {a.numel()}")
    if ((a < 0) | (a >= len(ACTIONS))).any():
        raise ValueError(f"action out of range: {a.tolist()}; valid actions are 0..5 = {ACTIONS}")
    return a
