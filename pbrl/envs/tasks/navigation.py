"""The ManiSkill/SAPIEN backend of the navigation tasks: the task rules in a rendered house.

No physics is simulated. The rules (``rules.py``: kinematics on the reachability raster, sub-rewards,
metrics, state observation) are shared with the render-free grid backend; this class adds what
needs a scene: the house built from SAPIEN primitives (or ManiSkill's AI2-THOR scene builder), the
agent camera as a ManiSkill sensor on a kinematic mount posed at the base pose pitched by the
camera horizon, and visibility from the segmentation image (enough pixels of an instance, a
fraction of the image so 64x64 and 224x224 agree, within ``visibility_distance``). On the CPU
backend num_envs is 1 and vectorisation is across processes; on the GPU backend it is batched.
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
from pbrl.envs.tasks.rules import (
    ACTIONS,
    DONE,
    LOOK_DOWN,
    LOOK_UP,
    MOVE_AHEAD,
    ROTATE_LEFT,
    ROTATE_RIGHT,
    NavigationRules,
    parse_actions,
    uniform_reward,
)

OBS_MODES = ("rgb", "rgbd", "state", "rgb+state", "rgbd+state")
HOUSE_SOURCES = ("procedural", "ai2thor")
__all__ = [
    "ACTIONS",
    "DONE",
    "LOOK_DOWN",
    "LOOK_UP",
    "MOVE_AHEAD",
    "ROTATE_LEFT",
    "ROTATE_RIGHT",
    "OBS_MODES",
    "HouseNavigationEnv",
]


class _NoFullCollect:
    """Stands in for the ``gc`` module inside ManiSkill's ``_clear``: its ``collect()`` does nothing."""

    @staticmethod
    def collect(*args, **kwargs) -> int:
        return 0


def _mount_quaternion(yaw, pitch, cos, sin) -> list:
    """The camera mount's orientation Rz(yaw) * Ry(pitch) as (w, x, y, z): floats with ``math``'s
    cos/sin, tensors [N] with torch's."""
    a, b, c, d = cos(yaw / 2), sin(yaw / 2), cos(pitch / 2), sin(pitch / 2)
    return [a * c, -b * d, a * d, b * c]


class HouseNavigationEnv(BaseEnv):
    """Base class of PBRL-ObjectNav-v0 and PBRL-FleeNav-v0 (see their rules' docstrings).

    The agent's state (``pos``, ``heading_idx``, ``horizon``, ``goal``, ``visible``, ``ht``, ...) lives
    on ``self.rules``; reading it through the env (``env.pos``) is the same.
    """

    SUPPORTED_OBS_MODES = OBS_MODES + ("rgb+depth+segmentation", "rgb+segmentation")
    SUPPORTED_REWARD_MODES = ("dense", "none")
    RULES: type[NavigationRules] = NavigationRules
    OBJECTIVES: tuple[str, ...] = ()
    _task_kwargs: dict = {}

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
        self.camera_height, self.fov_degrees = camera_height, fov_degrees
        self.visibility_distance, self.visible_pixel_fraction = visibility_distance, visible_pixel_fraction
        self.randomize_materials = randomize_materials
        self.target_categories = list(self.preset.target_categories)
        self._rule_kwargs = dict(
            target_categories=self.target_categories,
            max_steps=max_steps,
            step_size=step_size,
            rotate_degrees=rotate_degrees,
            look_degrees=look_degrees,
            horizon_limits=horizon_limits,
            start_horizon=start_horizon,
            camera_height=camera_height,
            fov_degrees=fov_degrees,
            visibility_distance=visibility_distance,
            success_distance=success_distance,
            objectives=objectives,
            mirror_probability=mirror_probability,
            grid_resolution=self.preset.grid_resolution,
            **self._task_kwargs,
        )
        self.rules: NavigationRules | None = None
        self._explicit_houses = [h if isinstance(h, House) else House.from_json(h) for h in (houses or [])]
        self._house_seeds = list(house_seeds) if house_seeds is not None else None
        self._ai2thor = None  # AI2THORHouseSource when house_source == "ai2thor"
        if house_source == "ai2thor":
            from pbrl.envs.houses.ai2thor import AI2THORHouseSource, dataset_for_preset

            self._ai2thor = AI2THORHouseSource(
                dataset_for_preset(house_preset, ai2thor_dataset),
                self.target_categories,
                self.preset.name,
                self.preset.grid_resolution,
                self.preset.agent_radius,
                success_distance,
            )
            self._ai2thor.split_seeds(house_split)
        self._house_cursor = 0
        self.houses: list[House] = []
        self._step_result: dict | None = None  # the rules' result of the last step: what evaluate() reports
        if render_backend is None:
            render_backend = "gpu" if torch.cuda.is_available() else "cpu"
        ms_obs = "rgb+depth+segmentation" if "rgbd" in obs_mode else "rgb+segmentation"
        super().__init__(
            *args,
            obs_mode=ms_obs,
            robot_uids="none",
            render_backend=render_backend,
            reconfiguration_freq=house_change_every,
            **kwargs,
        )
        self.single_action_space = gym.spaces.Discrete(len(ACTIONS))
        self.action_space = (
            self.single_action_space if self.num_envs == 1 else gym.spaces.MultiDiscrete([len(ACTIONS)] * self.num_envs)
        )

    def __getattr__(self, name: str):
        rules = self.__dict__.get("rules")
        if rules is not None and not name.startswith("__"):
            try:
                return getattr(rules, name)
            except AttributeError:
                pass
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __setattr__(self, name: str, value):
        """Assigning a rules attribute through the env (``env.heading_idx = ...``) sets it on the rules."""
        rules = self.__dict__.get("rules")
        if rules is not None and name not in self.__dict__ and name in rules.__dict__:
            setattr(rules, name, value)
        else:
            super().__setattr__(name, value)

    # ================================================================== scene
    @property
    def _default_sensor_configs(self):
        return [
            CameraConfig(
                "agent_view",
                pose=sapien.Pose(),
                width=self.resolution,
                height=self.resolution,
                fov=math.radians(self.fov_degrees),
                near=0.02,
                far=30.0,
                mount=self.agent_mount,
            )
        ]

    @property
    def _default_human_render_camera_configs(self):
        return []

    def _next_houses(self) -> list[House]:
        if self._explicit_houses:
            out = [
                self._explicit_houses[(self._house_cursor + i) % len(self._explicit_houses)]
                for i in range(self.num_envs)
            ]
            self._house_cursor += self.num_envs
            return out
        if self._forced_seed is not None:
            seeds = [self._forced_seed] * self.num_envs
        elif self._house_seeds is not None:
            seeds = [self._house_seeds[(self._house_cursor + i) % len(self._house_seeds)] for i in range(self.num_envs)]
            self._house_cursor += self.num_envs
        else:
            split = (
                self._ai2thor.split_seeds(self.house_split) if self._ai2thor else self.preset.seeds(self.house_split)
            )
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

    # ================================================================== ManiSkill internals
    # The only uses of ManiSkill's private names, both for speed on the CPU backend (measured by
    # benchmarks/env_throughput.py): ``_clear`` (the house-change hook) and ``_render_cameras``.

    #: ManiSkill's ``_clear`` runs a full ``gc.collect()`` at every house change (0.5-0.9 s in a process
    #: holding torch, for a CPU scene that reference counting already frees): collect every N changes.
    FULL_GC_EVERY = 10
    _clears = 0

    def _clear(self):
        """ManiSkill's ``BaseEnv._clear`` (drop the scene, sensors, viewer), its full GC thinned out on CPU."""
        from mani_skill.envs import sapien_env

        gpu = self.scene is not None and self.gpu_sim_enabled  # GPU memory is what the full GC releases
        self._clears += 1
        if gpu or self._clears % self.FULL_GC_EVERY == 0:
            return super()._clear()
        gc_module = sapien_env.gc
        sapien_env.gc = _NoFullCollect  # the name ``gc`` of ManiSkill's module, for this call only
        try:
            super()._clear()
        finally:
            sapien_env.gc = gc_module

    def _sapien_render_camera(self):
        """The SAPIEN render camera under ManiSkill's agent-view ``Camera`` (its public ``get_obs``
        copies and converts every texture: 1.5x slower than reading the two we need)."""
        return self.scene.sensors["agent_view"].camera._render_cameras[0]

    def _after_reconfigure(self, options):
        if self.rules is None:
            self.rules = self.RULES(self.num_envs, self.device, **self._rule_kwargs)
        for i, (house, actors) in enumerate(zip(self.houses, self.object_actors)):
            self.rules.set_house(i, house, [int(a.per_scene_id[0]) for a in actors])
        # world position of each house frame: ManiSkill builds AI2-THOR scenes where their scene files put them
        origins = [list(h.origin) if self._ai2thor is not None else [0.0, 0.0, 0.0] for h in self.houses]
        self._world_origin = torch.tensor(origins, dtype=torch.float32, device=self.device)

    # ================================================================== episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        self.rules.initialize_episodes(env_idx.tolist(), self._batched_episode_rng, options)
        self._update_mount()

    def reset(self, seed=None, options=None):
        """Reset (all envs, or ``options["env_idx"]``). A seeded reset restarts the env's random
        stream: it rebuilds the house drawn from that seed, so the same seed gives the same house and
        the same episode. Options: ``house_seed``, ``goal_category``, ``start_position``,
        ``start_heading``, ``reconfigure``."""
        options = dict(options or {})
        if seed is not None and "env_idx" not in options:
            options.setdefault("reconfigure", True)
            if self.rules is not None:
                self.rules.category_counts.clear()
            self._house_cursor = 0
        if "house_seed" in options:  # a replayed episode: its house, rebuilt unless this scene already holds it
            options["reconfigure"] = not self._holds_house(int(options["house_seed"]))
        self._step_result = None  # evaluate() reports a reset (no sub-rewards yet)
        obs, info = super().reset(seed=seed, options=options)
        if seed is not None:
            self._np_random, _ = gym.utils.seeding.np_random(int(np.atleast_1d(seed)[0]))
        idx = torch.as_tensor(
            options.get("env_idx", torch.arange(self.num_envs, device=self.device)), device=self.device
        )
        self.rules.observe_reset(idx, self.rules.visible)
        if "state" in obs:  # the state's seen-object patch includes what the first view pre-marked
            obs["state"] = self.rules.state_obs()
        return obs, info

    def _holds_house(self, seed: int) -> bool:
        """Whether the scene already holds house ``seed`` as built for any episode: one env, a generated
        house, no per-episode materials. The K+1 rows of a replayed episode then share one build (a
        rebuild per row was 29 % of a SAPIEN transfer's rollout), and the episode is the same: ManiSkill seeds the
        episode RNG from the reset seed whether or not it reconfigures, and nothing an episode does
        changes the static scene (the agent mount is placed at each episode's start)."""
        return (
            len(self.houses) == 1  # one env, and a scene built already
            and self._ai2thor is None
            and not self._explicit_houses
            and self.randomize_materials <= 0
            and int(self.houses[0].seed) == seed
        )

    # ================================================================== kinematics -> camera
    def _update_mount(self):
        r = self.rules
        if not self.gpu_sim_enabled and self.num_envs == 1:  # the CPU scene: one sapien.Pose, plain floats
            q = _mount_quaternion(float(r.heading()[0]), math.radians(float(r.horizon[0])), math.cos, math.sin)
            x, y = (r.pos[0] + self._world_origin[0, :2]).tolist()
            z = self.camera_height + float(self._world_origin[0, 2])
            self.agent_mount.set_pose(sapien.Pose([x, y, z], q))
            return
        q = torch.stack(_mount_quaternion(r.heading(), torch.deg2rad(r.horizon), torch.cos, torch.sin), -1)
        p = (
            torch.cat([r.pos, torch.full((self.num_envs, 1), self.camera_height, device=self.device)], -1)
            + self._world_origin
        )
        self.agent_mount.set_pose(Pose.create_from_pq(p, q))

    # ================================================================== observation
    def _render(self, while_rendering=None) -> dict:
        """Render the agent camera: rgb uint8 [N, H, W, 3], segmentation [N, H, W, 1], depth (mm).
        ``while_rendering`` (a callable) runs between submitting the frame and reading it back: the
        CPU renderer draws it meanwhile, so work placed there costs far less than before or after
        (``benchmarks/RESULTS.md``)."""
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        cam = self.scene.sensors["agent_view"]
        want_depth = "rgbd" in self.pbrl_obs_mode
        if self.gpu_sim_enabled or self.backend.render_backend == "sapien_cuda":
            cam.capture()
            if while_rendering is not None:
                while_rendering()
            out = cam.get_obs(rgb=True, depth=want_depth, segmentation=True, position=False)
            if want_depth:
                out["depth"] = out["depth"].float() / 1000.0
            return out
        rc = self._sapien_render_camera()  # CPU renderer: the two textures straight into tensors
        rc.take_picture()
        if while_rendering is not None:
            while_rendering()
        color = torch.from_numpy(rc.get_picture("Color"))
        ps = torch.from_numpy(rc.get_picture("PositionSegmentation"))
        out = {"rgb": color[None, ..., :3], "segmentation": ps[None, ..., 3:4]}
        if want_depth:
            out["depth"] = -ps[None, ..., 2:3].float() / 1000.0
        return out

    def _compute_visibility(self, seg: torch.Tensor) -> torch.Tensor:
        """bool [N, O]: instances with enough pixels in view and within the visibility distance."""
        ht = self.rules.ht
        n, o = ht.obj_valid.shape
        # segmentation id -> bincount bin: env i's object slots at i * (o + 1) + slot, the rest at + o
        bins = ht.per_house(
            "seg_bins",
            lambda: (
                torch.where(ht.seg_to_slot >= 0, ht.seg_to_slot, o)
                + (torch.arange(n, device=self.device) * (o + 1))[:, None]
            ),
        )
        ids = seg.reshape(n, -1).long().clamp_(0, bins.shape[1] - 1)
        counts = torch.bincount(torch.gather(bins, 1, ids).reshape(-1), minlength=n * (o + 1)).view(n, o + 1)
        threshold = max(1, int(round(self.visible_pixel_fraction * seg.shape[1] * seg.shape[2])))
        near = self.rules.agent_box_distance() <= self.visibility_distance
        return (counts[:, :o] >= threshold) & near & ht.obj_valid

    def _observe(self) -> dict:
        """Render at the current pose and update the rules' visibility; returns the sensor images."""
        sensor = self._render()
        self.rules.visible = self._compute_visibility(sensor["segmentation"])
        return sensor

    def _obs_from(self, sensor: dict) -> dict:
        mirrored = self.rules.mirrored
        if mirrored.any():
            m = mirrored.view(-1, 1, 1, 1)
            sensor = {k: torch.where(m, v.flip(2), v) for k, v in sensor.items()}
        obs: dict[str, torch.Tensor] = {}
        if "rgb" in self.pbrl_obs_mode:
            obs["rgb"] = sensor["rgb"]
        if "rgbd" in self.pbrl_obs_mode:
            obs["depth"] = sensor["depth"]
        if "state" in self.pbrl_obs_mode:
            obs["state"] = self.rules.state_obs()
        obs.update(self.rules.task_obs())
        return obs

    def get_obs(self, info=None, unflattened=False):
        return self._obs_from(self._observe())

    def state_dim(self) -> int:
        return self.rules.state_dim()

    # ================================================================== step
    def step(self, action):
        """ManiSkill's step in this task's terms: ``BaseEnv.step`` drives a robot controller and ends an
        episode on ``success | fail``; here an action is a kinematic move on the reachable cells (no
        robot, no physics step), an episode ends on ``Done`` or after T, and FleeNav's success is a
        score. The rest is ManiSkill's pattern: :meth:`evaluate` reports success and the metrics, the
        base class's ``get_info`` builds ``info`` from it and ``get_reward`` the reward."""
        a = parse_actions(action, self.num_envs, self.device)
        blocked = self.rules.apply_action(a)
        self._elapsed_steps += 1
        self._update_mount()
        sensor = self._render(while_rendering=lambda: self.rules.step_pose(a))
        self._step_result = {
            **self.rules.step_rewards(a, self._compute_visibility(sensor["segmentation"])),
            "collided": blocked,
        }
        info = self.get_info()
        obs = self._obs_from(sensor)
        reward = self.get_reward(obs=obs, action=a, info=info)
        return obs, reward, info.pop("terminated"), info.pop("truncated"), info

    def evaluate(self) -> dict:
        """Success, sub-rewards, task reward, the episode metrics (valid where ``episode_done``) and the
        counters of the last step; at a reset, zero rewards and the new episodes' counters."""
        out = self._step_result
        if out is None:
            out = {
                "sub_rewards": torch.zeros(self.num_envs, len(self.OBJECTIVES), device=self.device),
                "task_reward": torch.zeros(self.num_envs, device=self.device),
            }
        return {**out, **self._counters(), "episode_done": self.rules.episode_done.clone()}

    def compute_dense_reward(self, obs, action, info):
        """Task reward + uniform-weighted sub-rewards (a RewardWeightTransform replaces the weighting)."""
        return uniform_reward(info["sub_rewards"], info["task_reward"])

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)

    def _counters(self) -> dict:
        r = self.rules
        return {
            "elapsed_steps": r.elapsed.clone(),
            "collisions": r.collisions.clone(),
            "path_length": r.path_length.clone(),
        }

    # ================================================================== ManiSkill hooks without a role here
    def _get_obs_agent(self):
        return {}

    def get_state_dict(self):
        return self.scene.get_sim_state()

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
