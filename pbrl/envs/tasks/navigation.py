"""The shared part of the navigation tasks: a kinematic mobile base with a camera in a house.

No physics is simulated. The base moves on the house's reachability raster (a ``MoveAhead`` whose
path leaves the reachable cells does not move and counts a collision); the camera is a ManiSkill
sensor mounted on a kinematic actor whose pose is the base pose pitched by the camera horizon.
Visibility of an object = enough of its pixels in the segmentation image (a fraction of the image,
so 64x64 and 224x224 agree) within ``visibility_distance``. All per-step logic is batched torch over
``num_envs`` (ManiSkill's GPU backend); on the CPU backend num_envs is 1 and vectorisation is across
processes.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs.pose import Pose

from pbrl.envs.houses.generator import generate_house
from pbrl.envs.houses.house import House
from pbrl.envs.houses.presets import get_preset
from pbrl.envs.houses.scene_builder import HouseSceneBuilder
from pbrl.envs.tasks import objectives as O
from pbrl.envs.tasks.house_tensors import DistanceFieldCache, HouseTensors

ACTIONS = ("MoveAhead", "RotateRight", "RotateLeft", "Done", "LookUp", "LookDown")
MOVE_AHEAD, ROTATE_RIGHT, ROTATE_LEFT, DONE, LOOK_UP, LOOK_DOWN = range(6)
OBS_MODES = ("rgb", "rgbd", "state", "rgb+state", "rgbd+state")
HOUSE_SOURCES = ("procedural", "ai2thor")


class HouseNavigationEnv(BaseEnv):
    """Base class of PBRL-ObjectNav-v0 and PBRL-FleeNav-v0 (see their docstrings)."""

    SUPPORTED_OBS_MODES = OBS_MODES + ("rgb+depth+segmentation", "rgb+segmentation")
    SUPPORTED_REWARD_MODES = ("dense", "none")
    OBJECTIVES: tuple[str, ...] = ()
    STATE_TASK_DIM = 0

    def __init__(
        self,
        *args,
        obs_mode: str = "rgb",
        house_preset: str = "procthor",
        house_split: str = "train",
        house_source: str = "procedural",
        houses: list | None = None,
        house_seeds: list[int] | None = None,
        house_change_every: int = 10,
        ai2thor_dataset: str | None = None,
        resolution: int = 64,
        max_steps: int = 500,
        step_size: float = 0.25,
        rotate_degrees: float = 30.0,
        look_degrees: float = 30.0,
        horizon_limits: tuple[float, float] = (-30.0, 60.0),
        start_horizon: float = 30.0,
        camera_height: float = 0.87,
        fov_degrees: float = 63.453,
        visibility_distance: float = 1.0,
        visible_pixel_fraction: float = 0.001,
        success_distance: float = 1.0,
        objectives: dict | None = None,
        mirror_probability: float = 0.0,
        randomize_materials: float = 0.0,
        render_backend: str | None = None,
        **kwargs,
    ):
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; choose one of {OBS_MODES}")
        if house_source not in HOUSE_SOURCES:
            raise ValueError(f"unknown house_source {house_source!r}; choose one of {HOUSE_SOURCES}")
        self.preset = get_preset(house_preset)
        self.preset.seeds(house_split)  # validates the split name
        self.house_split = house_split
        self.house_source = house_source
        self.pbrl_obs_mode = obs_mode
        self.resolution = int(resolution)
        self.max_episode_steps = int(max_steps)
        self.step_size, self.rotate_deg, self.look_deg = step_size, rotate_degrees, look_degrees
        self.horizon_limits, self.start_horizon = tuple(horizon_limits), start_horizon
        self.camera_height, self.fov_degrees = camera_height, fov_degrees
        self.visibility_distance, self.visible_pixel_fraction = visibility_distance, visible_pixel_fraction
        self.success_distance = success_distance
        self.obj_cfg = O.ObjectiveConfig(**(objectives or {}))
        self.obj_cfg.validate()
        self.mirror_probability, self.randomize_materials = mirror_probability, randomize_materials
        self.target_categories = list(self.preset.target_categories)
        self._explicit_houses = [h if isinstance(h, House) else House.from_json(h) for h in (houses or [])]
        self._house_seeds = list(house_seeds) if house_seeds is not None else None
        self._ai2thor = None  # AI2THORHouseSource when house_source == "ai2thor"
        if house_source == "ai2thor":
            from pbrl.envs.houses.ai2thor import AI2THORHouseSource, dataset_for_preset

            self._ai2thor = AI2THORHouseSource(dataset_for_preset(house_preset, ai2thor_dataset), self.target_categories,
                                               self.preset.name, self.preset.grid_resolution, self.preset.agent_radius,
                                               success_distance)
            self._ai2thor.split_seeds(house_split)
        self._field_cache = DistanceFieldCache()
        self._house_cursor = 0
        self._category_counts: dict[str, int] = {}
        self.houses: list[House] = []
        self.reward_weights: torch.Tensor | None = None
        if render_backend is None:
            render_backend = "gpu" if torch.cuda.is_available() else "cpu"
        ms_obs = "rgb+depth+segmentation" if "rgbd" in obs_mode else "rgb+segmentation"
        super().__init__(*args, obs_mode=ms_obs, robot_uids="none", render_backend=render_backend,
                         reconfiguration_freq=house_change_every, **kwargs)
        self.single_action_space = gym.spaces.Discrete(len(ACTIONS))
        self.action_space = self.single_action_space if self.num_envs == 1 else gym.spaces.MultiDiscrete([len(ACTIONS)] * self.num_envs)

    # ================================================================== scene
    @property
    def _default_sensor_configs(self):
        return [CameraConfig("agent_view", pose=sapien.Pose(), width=self.resolution, height=self.resolution,
                             fov=math.radians(self.fov_degrees), near=0.02, far=30.0, mount=self.agent_mount)]

    @property
    def _default_human_render_camera_configs(self):
        return []

    def _next_houses(self) -> list[House]:
        if self._explicit_houses:
            out = [self._explicit_houses[(self._house_cursor + i) % len(self._explicit_houses)] for i in range(self.num_envs)]
            self._house_cursor += self.num_envs
            return out
        if self._forced_seed is not None:
            seeds = [self._forced_seed] * self.num_envs
        elif self._house_seeds is not None:
            seeds = [self._house_seeds[(self._house_cursor + i) % len(self._house_seeds)] for i in range(self.num_envs)]
            self._house_cursor += self.num_envs
        else:
            split = self._ai2thor.split_seeds(self.house_split) if self._ai2thor else self.preset.seeds(self.house_split)
            seeds = [int(split[int(self._batched_episode_rng[i].randint(len(split)))]) for i in range(self.num_envs)]
        if self._ai2thor is not None:
            return [self._ai2thor.house(self.house_split, s) for s in seeds]
        return [generate_house(s, self.preset) for s in seeds]

    _forced_seed: int | None = None

    def _load_scene(self, options: dict):
        self._forced_seed = options.get("house_seed")
        self.houses = self._next_houses()
        b = self.scene.create_actor_builder()
        b.initial_pose = sapien.Pose([0, 0, self.camera_height])
        self.agent_mount = b.build_kinematic(name="agent_mount")
        if self._ai2thor is not None:  # ManiSkill's own AI2-THOR scene builder
            built = self._ai2thor.build(self, self.houses)
        else:
            rng = np.random.default_rng(int(self._episode_seed[0])) if self.randomize_materials > 0 else None
            built = HouseSceneBuilder(self, self.randomize_materials).build(self.houses, rng)
        self.object_actors = [b.object_actors for b in built]

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light([0.3, 0.3, 0.3])
        self.scene.add_directional_light([0.3, 0.5, -1.0], [0.5, 0.5, 0.5])

    #: ManiSkill's ``_clear`` runs a full ``gc.collect()`` at every house change (0.5-0.9 s in a process
    #: holding torch, for a CPU scene that reference counting already frees): collect every N changes.
    FULL_GC_EVERY = 10
    _clears = 0

    def _clear(self):
        """ManiSkill's ``BaseEnv._clear`` (drop the scene, sensors, viewer), with the full GC thinned out."""
        import gc

        gpu = self.scene is not None and self.gpu_sim_enabled  # GPU memory is what the full GC releases
        self._close_viewer()
        self.agent = None
        self._sensors = dict()
        self._human_render_cameras = dict()
        self.scene = None
        self._hidden_objects = []
        self._clears += 1
        if gpu or self._clears % self.FULL_GC_EVERY == 0:
            gc.collect()

    def _after_reconfigure(self, options):
        self.ht = HouseTensors.build(self.houses, self.object_actors, self.target_categories, self.device)
        # world position of each house frame: ManiSkill builds AI2-THOR scenes where their scene files put them
        origins = [list(h.origin) if self._ai2thor is not None else [0.0, 0.0, 0.0] for h in self.houses]
        self._world_origin = torch.tensor(origins, dtype=torch.float32, device=self.device)
        res = self.obj_cfg.house_explore_cell
        h = max(int(math.ceil(x.depth / res)) for x in self.houses)
        w = max(int(math.ceil(x.width / res)) for x in self.houses)
        self._visited_shape = (h, w)
        self.n_total_targets = (self.ht.obj_category >= 0).sum(-1)
        self._safety_offsets = O.safety_offsets(self.obj_cfg, self.device)
        self._alloc_state()

    def _alloc_state(self):
        n, d = self.num_envs, self.device
        z = lambda *s, dtype=torch.float32: torch.zeros(*s, dtype=dtype, device=d)  # noqa: E731
        self.pos, self.start_pos = z(n, 2), z(n, 2)
        self.heading_idx = z(n, dtype=torch.long)
        self.horizon = z(n)
        self.mirrored = z(n, dtype=torch.bool)
        self.path_length, self.collisions = z(n), z(n, dtype=torch.long)
        self.visited = z(n, *self._visited_shape, dtype=torch.bool)
        self.seen = z(n, self.ht.obj_valid.shape[1], dtype=torch.bool)
        self.visible = z(n, self.ht.obj_valid.shape[1], dtype=torch.bool)
        self.ever_saw_goal = z(n, dtype=torch.bool)
        self.episode_done = z(n, dtype=torch.bool)
        self._alloc_task_state()

    def _alloc_task_state(self):
        pass

    # ================================================================== episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        for i in env_idx.tolist():
            rng = self._batched_episode_rng[i]
            house = self.houses[i]
            start_xy, heading = self._sample_episode(i, house, rng, options)
            self.pos[i] = torch.as_tensor(start_xy, dtype=torch.float32, device=self.device)
            self.heading_idx[i] = int(heading)
            self.mirrored[i] = bool(rng.rand() < self.mirror_probability)
        idx = env_idx.to(self.device)
        self.start_pos[idx] = self.pos[idx]
        self.horizon[idx] = self.start_horizon
        self.path_length[idx] = 0
        self.collisions[idx] = 0
        self.visited[idx] = False
        self.seen[idx] = False
        self.ever_saw_goal[idx] = False
        self.episode_done[idx] = False
        self._mark_visited(idx)
        self._reset_task_state(idx)
        self._update_mount()

    def _sample_episode(self, i: int, house: House, rng, options) -> tuple[np.ndarray, int]:
        raise NotImplementedError

    def _reset_task_state(self, idx: torch.Tensor):
        pass

    def _random_heading(self, rng) -> int:
        return int(rng.randint(int(round(360 / self.rotate_deg))))

    def reset(self, seed=None, options=None):
        """Reset (all envs, or ``options["env_idx"]``). A seeded reset restarts the env's random
        stream: it rebuilds the house drawn from that seed, so the same seed gives the same house and
        the same episode. Options: ``house_seed``, ``goal_category``, ``start_position``,
        ``start_heading``, ``reconfigure``."""
        options = dict(options or {})
        if seed is not None and "env_idx" not in options:
            options.setdefault("reconfigure", True)
            self._category_counts.clear()
            self._house_cursor = 0
        if "house_seed" in options:
            options["reconfigure"] = True
        obs, info = super().reset(seed=seed, options=options)
        if seed is not None:
            self._np_random, _ = gym.utils.seeding.np_random(int(np.atleast_1d(seed)[0]))
        idx = options.get("env_idx", torch.arange(self.num_envs, device=self.device))
        idx = torch.as_tensor(idx, device=self.device)
        self.seen[idx] |= self.visible[idx]  # objects visible at the start are pre-marked
        self._after_reset_observation(idx)
        info.update(self._step_info(torch.zeros(self.num_envs, len(self.OBJECTIVES), device=self.device),
                                    torch.zeros(self.num_envs, device=self.device)))
        return obs, info

    def _after_reset_observation(self, idx):
        pass

    # ================================================================== kinematics
    def heading(self) -> torch.Tensor:
        return self.heading_idx.float() * math.radians(self.rotate_deg)

    def _update_mount(self):
        yaw, pitch = self.heading(), torch.deg2rad(self.horizon)
        a, b = torch.cos(yaw / 2), torch.sin(yaw / 2)
        c, d = torch.cos(pitch / 2), torch.sin(pitch / 2)
        q = torch.stack([a * c, -b * d, a * d, b * c], -1)
        p = torch.cat([self.pos, torch.full((self.num_envs, 1), self.camera_height, device=self.device)], -1) + self._world_origin
        self.agent_mount.set_pose(Pose.create_from_pq(p, q))

    def _parse_action(self, action) -> torch.Tensor:
        if action is None:
            raise ValueError("action is None; expected an integer in 0..5 per env")
        a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action, device=self.device)
        if a.is_floating_point():
            if not torch.all(a == torch.round(a)):
                raise ValueError(f"actions must be integers 0..5 ({', '.join(ACTIONS)}), got {a.tolist()}")
        a = a.long().reshape(-1)
        if a.numel() != self.num_envs:
            raise ValueError(f"expected {self.num_envs} action(s), got {a.numel()}")
        if ((a < 0) | (a >= len(ACTIONS))).any():
            raise ValueError(f"action out of range: {a.tolist()}; valid actions are 0..5 = {ACTIONS}")
        return a

    def _apply_action(self, a: torch.Tensor) -> torch.Tensor:
        """Move / turn / look; returns the bool mask of blocked MoveAheads (collisions)."""
        rr, rl = a == ROTATE_RIGHT, a == ROTATE_LEFT
        rr, rl = torch.where(self.mirrored, rl, rr), torch.where(self.mirrored, rr, rl)
        steps = int(round(360 / self.rotate_deg))
        self.heading_idx = (self.heading_idx + rl.long() - rr.long()) % steps
        self.horizon = (self.horizon + self.look_deg * ((a == LOOK_DOWN).float() - (a == LOOK_UP).float())).clamp(*self.horizon_limits)
        move = a == MOVE_AHEAD
        h = self.heading()
        delta = torch.stack([torch.cos(h), torch.sin(h)], -1) * self.step_size
        n_samples = max(int(math.ceil(self.step_size / (self.ht.resolution * 0.5))), 2)
        t = torch.linspace(0, 1, n_samples + 1, device=self.device)[1:]
        pts = self.pos[:, None, :] + t[None, :, None] * delta[:, None, :]
        free = self.ht.lookup(self.ht.reachable, pts, False).all(-1)
        ok = move & free
        self.pos = torch.where(ok[:, None], self.pos + delta, self.pos)
        self.path_length = self.path_length + ok.float() * self.step_size
        blocked = move & ~free
        self.collisions = self.collisions + blocked.long()
        return blocked

    def _mark_visited(self, idx=None) -> torch.Tensor:
        """Mark the current 0.25 m exploration cell; returns bool [N] 'first visit'."""
        res = self.obj_cfg.house_explore_cell
        r = (self.pos[:, 1] / res).long().clamp(0, self._visited_shape[0] - 1)
        c = (self.pos[:, 0] / res).long().clamp(0, self._visited_shape[1] - 1)
        env = torch.arange(self.num_envs, device=self.device)
        new = ~self.visited[env, r, c]
        if idx is not None:
            mask = torch.zeros_like(new)
            mask[idx] = True
            new = new & mask
        self.visited[env[new], r[new], c[new]] = True
        return new

    def unreachable_in_window(self) -> torch.Tensor:
        """Unreachable cells in the 13x13 safety window around the agent (beyond the house counts)."""
        pts = self.pos[:, None, :] + self._safety_offsets[None]
        return (~self.ht.lookup(self.ht.reachable, pts, False)).sum(-1)

    # ================================================================== observation
    def _render(self) -> dict:
        """Render the agent camera: rgb uint8 [N, H, W, 3], segmentation [N, H, W, 1], depth (mm)."""
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        cam = self.scene.sensors["agent_view"]
        want_depth = "rgbd" in self.pbrl_obs_mode
        if self.gpu_sim_enabled or self.backend.render_backend == "sapien_cuda":
            cam.capture()
            out = cam.get_obs(rgb=True, depth=want_depth, segmentation=True, position=False)
            if want_depth:
                out["depth"] = out["depth"].float() / 1000.0
            return out
        # CPU renderer: read the two textures straight into tensors (no copies, no transforms)
        rc = cam.camera._render_cameras[0]
        rc.take_picture()
        color = torch.from_numpy(rc.get_picture("Color"))
        ps = torch.from_numpy(rc.get_picture("PositionSegmentation"))
        out = {"rgb": color[None, ..., :3], "segmentation": ps[None, ..., 3:4]}
        if want_depth:
            out["depth"] = -ps[None, ..., 2:3].float() / 1000.0
        return out

    def _compute_visibility(self, seg: torch.Tensor) -> torch.Tensor:
        """bool [N, O]: instances with enough pixels in view and within the visibility distance."""
        n, o = self.ht.obj_valid.shape
        ids = seg.reshape(n, -1).long().clamp_(0, self.ht.seg_to_slot.shape[1] - 1)
        slot = torch.gather(self.ht.seg_to_slot, 1, ids)
        slot = torch.where(slot >= 0, slot, o) + (torch.arange(n, device=self.device) * (o + 1))[:, None]
        counts = torch.bincount(slot.reshape(-1), minlength=n * (o + 1)).view(n, o + 1)
        threshold = max(1, int(round(self.visible_pixel_fraction * seg.shape[1] * seg.shape[2])))
        near = self.ht.box_distance(self.pos) <= self.visibility_distance
        return (counts[:, :o] >= threshold) & near & self.ht.obj_valid

    def get_obs(self, info=None, unflattened=False):
        sensor = self._render()
        self.visible = self._compute_visibility(sensor["segmentation"])
        if self.mirrored.any():
            m = self.mirrored.view(-1, 1, 1, 1)
            sensor = {k: torch.where(m, v.flip(2), v) for k, v in sensor.items()}
        obs: dict[str, torch.Tensor] = {}
        if "rgb" in self.pbrl_obs_mode:
            obs["rgb"] = sensor["rgb"]
        if "rgbd" in self.pbrl_obs_mode:
            obs["depth"] = sensor["depth"]
        if "state" in self.pbrl_obs_mode:
            obs["state"] = self._state_obs()
        obs.update(self._task_obs())
        return obs

    def _task_obs(self) -> dict:
        return {}

    def _egocentric_points(self, window: int, cell: float) -> torch.Tensor:
        half = window // 2
        k = torch.arange(-half, half + 1, device=self.device, dtype=torch.float32) * cell
        gx, gy = torch.meshgrid(k, k, indexing="xy")  # gx: forward, gy: left
        local = torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)
        h = self.heading()
        c, s = torch.cos(h)[:, None], torch.sin(h)[:, None]
        world = torch.stack([c * local[None, :, 0] - s * local[None, :, 1], s * local[None, :, 0] + c * local[None, :, 1]], -1)
        return self.pos[:, None, :] + world

    def _state_obs(self) -> torch.Tensor:
        """Compact state: pose, heading, horizon, task part, egocentric reachable and visited patches."""
        h = self.heading()
        pts = self._egocentric_points(self.obj_cfg.safety_window, self.obj_cfg.safety_cell)
        reach = self.ht.lookup(self.ht.reachable, pts, False).float()
        res = self.obj_cfg.house_explore_cell
        rc = torch.stack([torch.floor(pts[..., 1] / res), torch.floor(pts[..., 0] / res)], -1).long()
        inside = (rc >= 0).all(-1) & (rc[..., 0] < self._visited_shape[0]) & (rc[..., 1] < self._visited_shape[1])
        env = torch.arange(self.num_envs, device=self.device)[:, None].expand_as(rc[..., 0])
        vis = self.visited[env, rc[..., 0].clamp(0, self._visited_shape[0] - 1), rc[..., 1].clamp(0, self._visited_shape[1] - 1)]
        vis = (vis & inside).float()
        base = torch.stack([self.pos[:, 0] / 10, self.pos[:, 1] / 10, torch.cos(h), torch.sin(h), self.horizon / 60,
                            self._elapsed_steps.float().to(self.device) / self.max_episode_steps], -1)
        return torch.cat([base, self._state_task_part(), reach, vis], -1)

    def _state_task_part(self) -> torch.Tensor:
        return torch.zeros(self.num_envs, 0, device=self.device)

    def state_dim(self) -> int:
        return 6 + self.STATE_TASK_DIM + 2 * self.obj_cfg.safety_window ** 2

    # ================================================================== step
    def step(self, action):
        a = self._parse_action(action)
        if self.episode_done.any():
            done_envs = self.episode_done.nonzero().flatten().tolist()
            raise RuntimeError(f"env(s) {done_envs} finished their episode; call reset() (with options env_idx) first")
        prev = self._before_step_snapshot()
        blocked = self._apply_action(a)
        self._elapsed_steps += 1
        self._update_mount()
        obs = self.get_obs()
        sub, task_reward, success = self._task_step(a, prev)
        terminated = a == DONE
        truncated = (self._elapsed_steps.to(self.device) >= self.max_episode_steps) & ~terminated
        self.episode_done = terminated | truncated
        info = self._step_info(sub, task_reward)
        info["collided"] = blocked
        info["success"] = success
        if self.episode_done.any():
            info.update(self._episode_metrics(success))
        info["episode_done"] = self.episode_done.clone()
        w = self.reward_weights if self.reward_weights is not None else torch.full((len(self.OBJECTIVES),), 1.0 / len(self.OBJECTIVES), device=self.device)
        reward = task_reward + (sub * w).sum(-1)
        return obs, reward, terminated, truncated, info

    def _before_step_snapshot(self) -> dict:
        return {}

    def _task_step(self, a, prev) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def _step_info(self, sub, task_reward) -> dict:
        return {"sub_rewards": sub, "task_reward": task_reward, "elapsed_steps": self._elapsed_steps.clone(),
                "collisions": self.collisions.clone(), "path_length": self.path_length.clone()}

    def _episode_metrics(self, success) -> dict:
        raise NotImplementedError

    # ================================================================== ManiSkill hooks we do not use
    def evaluate(self) -> dict:
        return {}

    def _get_obs_agent(self):
        return {}

    def get_state_dict(self):
        return self.scene.get_sim_state()

    def compute_dense_reward(self, obs, action, info):
        return torch.zeros(self.num_envs, device=self.device)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)

    @property
    def single_observation_space(self) -> gym.spaces.Dict:
        r = self.resolution
        spaces: dict[str, Any] = {}
        if "rgb" in self.pbrl_obs_mode:
            spaces["rgb"] = gym.spaces.Box(0, 255, (r, r, 3), np.uint8)
        if "rgbd" in self.pbrl_obs_mode:
            spaces["depth"] = gym.spaces.Box(0, np.inf, (r, r, 1), np.float32)
        if "state" in self.pbrl_obs_mode:
            spaces["state"] = gym.spaces.Box(-np.inf, np.inf, (self.state_dim(),), np.float32)
        spaces.update(self._task_observation_spaces())
        return gym.spaces.Dict(spaces)

    def _task_observation_spaces(self) -> dict:
        return {}

    @property
    def observation_space(self) -> gym.spaces.Dict:
        return gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

    def update_obs_space(self, obs):
        pass
