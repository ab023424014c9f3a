"""The navigation tasks as a TorchRL ``EnvBase`` (batched, device-aware, full specs), and the one
factory ``make_env(cfg)`` that builds it (optionally with the RewardWeightTransform) from a config.

Keys of a step (TorchRL conventions, batch = ``[num_envs]``):
  observations: ``rgb`` uint8 [H, W, 3] · ``depth`` float [H, W, 1] · ``state`` float [S] ·
  ``goal`` int64 (ObjectNav) · ``pose`` float [4] (x, y in metres, heading rad, camera horizon
  deg down; for maps and logs, not a policy input) · ``sub_rewards`` float [K] · ``task_reward`` float [1] ·
  ``success`` float [1] and the task's episode metrics (valid where ``done``);
  ``reward`` float [1] (task reward + uniform-weighted sub-rewards until a RewardWeightTransform
  overwrites it) · ``done`` / ``terminated`` / ``truncated`` bool [1]; action: ``action`` int64.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from pbrl.configs.schema import EnvConfig, HouseConfig, RewardWeightsConfig, check_known_keys, field_names
from pbrl.envs.tasks.navigation import HouseNavigationEnv


def set_navigation_specs(
    env: EnvBase,
    *,
    obs_mode: str,
    resolution: int,
    state_dim: int,
    num_goals: int | None,
    num_objectives: int,
    metric_keys,
    potential: bool = False,
) -> None:
    """The specs of a navigation env (both backends): observations, action, reward, done (batch [N]).
    ``potential``: the env also emits ``potential`` [N, K] (shaping of the training reward)."""
    n, dev = env.batch_size[0], env.device
    env.observation_spec = observation_specs(
        n,
        dev,
        obs_mode=obs_mode,
        resolution=resolution,
        state_dim=state_dim,
        num_goals=num_goals,
        num_objectives=num_objectives,
        metric_keys=metric_keys,
        potential=potential,
    )
    env.action_spec = Categorical(6, shape=(n,), dtype=torch.int64, device=dev)
    env.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=dev)
    env.done_spec = Composite(
        done=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
        terminated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
        truncated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
        shape=(n,),
        device=dev,
    )


def observation_specs(
    n: int,
    dev,
    *,
    obs_mode: str,
    resolution: int,
    state_dim: int,
    num_goals: int | None,
    num_objectives: int,
    metric_keys,
    potential: bool = False,
) -> Composite:
    r = resolution
    obs: dict[str, Any] = {}
    if "rgb" in obs_mode:
        obs["rgb"] = Bounded(0, 255, shape=(n, r, r, 3), dtype=torch.uint8, device=dev)
    if "rgbd" in obs_mode:
        obs["depth"] = Unbounded(shape=(n, r, r, 1), dtype=torch.float32, device=dev)
    if "state" in obs_mode:
        obs["state"] = Unbounded(shape=(n, state_dim), dtype=torch.float32, device=dev)
    if num_goals is not None:
        obs["goal"] = Categorical(num_goals, shape=(n,), dtype=torch.int64, device=dev)
    obs["pose"] = Unbounded(shape=(n, 4), dtype=torch.float32, device=dev)
    obs["sub_rewards"] = Unbounded(shape=(n, num_objectives), dtype=torch.float32, device=dev)
    obs["task_reward"] = Unbounded(shape=(n, 1), dtype=torch.float32, device=dev)
    for m in metric_keys:
        obs[m] = Unbounded(shape=(n, 1), dtype=torch.float32, device=dev)
    if potential:
        obs["potential"] = Unbounded(shape=(n, num_objectives), dtype=torch.float32, device=dev)
    return Composite(obs, shape=(n,), device=dev)


def navigation_specs(cfg: dict) -> tuple[Composite, Categorical, tuple[str, ...]]:
    """What ``make_env(cfg)`` would expose to a policy (one env, with ``reward_weights``), from the
    config alone: no env, no SAPIEN scene is built. Returns (observation spec, action spec, objectives)."""
    from pbrl.envs.houses.presets import get_preset
    from pbrl.envs.tasks.fleenav import FleeNavRules, fleenav_objectives
    from pbrl.envs.tasks.objectives import OBJECTNAV_OBJECTIVES, ObjectiveConfig
    from pbrl.envs.tasks.objectnav import ObjectNavRules
    from pbrl.envs.tasks.rules import state_dim as state_layout_dim

    cfg = env_config(cfg)
    task = cfg.get("task", "objectnav")
    if task not in ("objectnav", "fleenav"):
        raise ValueError(f"navigation_specs: task {task!r} is not a navigation task")
    backend = cfg.get("backend") or "sapien"
    obs_mode = cfg.get("obs_mode", "state" if backend == "grid" else "rgb")
    objective_cfg = ObjectiveConfig.from_dict(cfg.get("objectives"))
    window = objective_cfg.safety_window
    rules = ObjectNavRules if task == "objectnav" else FleeNavRules
    objectives = OBJECTNAV_OBJECTIVES if task == "objectnav" else fleenav_objectives(bool(cfg.get("weighted_distance")))
    preset = get_preset((cfg.get("house") or {}).get("preset", "procthor"))
    state_dim = state_layout_dim(rules.state_task_dim(objective_cfg), window)
    obs = observation_specs(
        1,
        torch.device("cpu"),
        obs_mode=obs_mode,
        resolution=int(cfg.get("resolution", 64)),
        state_dim=state_dim,
        num_goals=len(preset.target_categories) if task == "objectnav" else None,
        num_objectives=len(objectives),
        metric_keys=rules.METRICS,
        potential=task == "objectnav" and (objective_cfg.object_potential > 0 or objective_cfg.safety_potential > 0),
    )
    obs["reward_weights"] = Unbounded(shape=(1, len(objectives)), dtype=torch.float32)
    return obs, Categorical(6, shape=(1,), dtype=torch.int64), tuple(objectives)


def reset_output(
    td: dict, previous: TensorDictBase | None, keep: torch.Tensor | None, batch_size, device
) -> TensorDictBase:
    """A (partial) reset's output for both backends: envs in the bool mask ``keep`` keep their last
    observation from ``previous``; no env is done."""
    if keep is not None and bool(keep.any()):
        for k, v in td.items():
            if k in previous.keys():
                v[keep] = previous.get(k)[keep].to(v.dtype)
    false = torch.zeros(batch_size[0], 1, dtype=torch.bool, device=device)
    td.update(done=false, terminated=false.clone(), truncated=false.clone())
    return TensorDict(td, batch_size=batch_size, device=device)


def action_indices(tensordict: TensorDictBase) -> torch.Tensor:
    """The ``action`` entry as integer indices (one-hot actions are argmax-ed)."""
    action = tensordict.get("action")
    return action.argmax(-1) if action.ndim > 1 and action.shape[-1] == 6 else action


class NavigationTorchRLEnv(EnvBase):
    """Wraps a (batched) :class:`HouseNavigationEnv`; partial resets through ``_reset``."""

    batch_locked = True

    def __init__(self, env: HouseNavigationEnv, device: torch.device | str | None = None):
        self.env = env
        n = env.num_envs
        super().__init__(batch_size=torch.Size([n]), device=device or env.device)
        self.metric_keys = env.RULES.METRICS
        self.objectives = tuple(env.OBJECTIVES)
        num_goals = len(env.target_categories) if "goal" in env.single_observation_space.spaces else None
        set_navigation_specs(
            self,
            obs_mode=env.pbrl_obs_mode,
            resolution=env.resolution,
            state_dim=env.state_dim(),
            num_goals=num_goals,
            num_objectives=len(self.objectives),
            metric_keys=self.metric_keys,
            potential=env.rules.has_potential(),
        )

    def _observation_td(self, obs: dict, info: dict) -> dict:
        n = self.env.num_envs
        out = {k: v.to(self.device) for k, v in obs.items()}
        e = self.env
        out["pose"] = torch.cat(
            [e.pos.reshape(n, 2).float(), e.heading().reshape(n, 1), e.horizon.reshape(n, 1).float()], dim=-1
        ).to(self.device)
        out["sub_rewards"] = info["sub_rewards"].to(self.device, torch.float32).reshape(n, -1)
        out["task_reward"] = info["task_reward"].to(self.device, torch.float32).reshape(n, 1)
        for m in self.metric_keys:
            v = info.get(m)
            out[m] = (
                torch.zeros(n, 1, device=self.device) if v is None else v.to(self.device, torch.float32).reshape(n, 1)
            )
        if e.rules.has_potential():
            out["potential"] = e.rules.potentials().to(self.device)
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        options: dict = dict(kwargs.get("options") or {})  # the task's reset options (house_seed, start_position, ...)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(-1).to(self.env.device)
            if not mask.all():
                options["env_idx"] = mask.nonzero().flatten()
        obs, info = self.env.reset(seed=self._pending_seed, options=options)
        self._pending_seed = None
        td = self._observation_td(obs, info)
        keep = None
        if "env_idx" in options:
            keep = ~tensordict.get("_reset").reshape(self.env.num_envs).to(self.device)
        return reset_output(td, tensordict, keep, self.batch_size, self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, reward, terminated, truncated, info = self.env.step(action_indices(tensordict).reshape(-1))
        n = self.env.num_envs
        td = self._observation_td(obs, info)
        term = terminated.to(self.device).reshape(n, 1)
        trunc = truncated.to(self.device).reshape(n, 1)
        td.update(
            reward=reward.to(self.device, torch.float32).reshape(n, 1),
            terminated=term,
            truncated=trunc,
            done=term | trunc,
        )
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    _pending_seed: int | None = None

    def _set_seed(self, seed: int | None):
        self._pending_seed = seed
        return seed

    def close(self, *, raise_if_closed: bool = True):
        self.env.close()
        super().close(raise_if_closed=raise_if_closed)


ENV_KEYS = field_names(EnvConfig)  # pbrl train's composition checks them; this checks plain dicts from Python
HOUSE_KEYS = field_names(HouseConfig)
REWARD_WEIGHT_KEYS = field_names(RewardWeightsConfig)
BACKENDS = ("sapien", "grid")


def env_config(cfg) -> dict:
    """An env config as plain dicts without its null entries (null = the env's default, as the
    schema ``pbrl.configs.schema.EnvConfig`` fills them in); unknown keys are an error naming them."""
    from pbrl.configs import to_plain

    c = {k: v for k, v in to_plain(cfg).items() if v is not None}
    check_known_keys(c, ENV_KEYS, "env config")
    for key, known in (("house", HOUSE_KEYS), ("reward_weights", REWARD_WEIGHT_KEYS)):
        if key in c:
            c[key] = {k: v for k, v in dict(c[key]).items() if v is not None}
            check_known_keys(c[key], known, f"{key} config")
    return c


def make_env(cfg) -> EnvBase:
    """Build the TorchRL env from a config (dict or OmegaConf)::

        task: objectnav | fleenav      num_envs: 1       obs_mode: rgb     resolution: 64
        backend: sapien | grid         (grid: render-free, obs_mode state, many envs per process)
        house: {preset, split, source, change_every, seeds, pool}
        reward_weights: {mode: dirichlet | fixed | list | none, weights: ..., seed: ...}

    Unknown keys are an error naming them.
    """
    import pbrl.envs  # noqa: F401  registers the tasks
    from pbrl.envs import TASK_IDS

    c = env_config(cfg)
    task = c.get("task", "objectnav")
    if task == "mo_gym":
        return _make_mo_gym_env(c)
    if task not in TASK_IDS:
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted([*TASK_IDS, 'mo_gym'])}")
    house = dict(c.get("house") or {})
    backend = c.get("backend") or "sapien"
    if backend not in BACKENDS:
        raise ValueError(f"unknown env backend {backend!r}; choose one of {BACKENDS}")
    if backend == "grid":
        base = _make_grid_env(task, c, house)
        return _with_reward_weights(base, c, len(base.objectives))
    if house.get("pool") is not None:
        raise ValueError(
            "house.pool is a grid-backend option (env.backend=grid); the SAPIEN env draws from the whole split"
        )
    kwargs = dict(
        num_envs=int(c.get("num_envs", 1)),
        obs_mode=c.get("obs_mode", "rgb"),
        resolution=int(c.get("resolution", 64)),
        max_steps=int(c.get("max_steps", 500)),
        house_preset=house.get("preset", "procthor"),
        house_split=house.get("split", "train"),
        house_source=house.get("source", "procedural"),
        house_change_every=int(house.get("change_every", 10)),
        house_seeds=house.get("seeds"),
        objectives=c.get("objectives"),
    )
    for k in (
        "sim_backend",
        "mirror_probability",
        "randomize_materials",
        "visibility_distance",
        "visible_pixel_fraction",
        "success_distance",
        "goal_categories",
        "weighted_distance",
        "ai2thor_dataset",
    ):
        if c.get(k) is not None:
            kwargs[k] = c[k]
    base = gym.make(TASK_IDS[task], **kwargs).unwrapped
    env: EnvBase = NavigationTorchRLEnv(base)
    if c.get("seed") is not None:
        env.set_seed(int(c["seed"]))
    return _with_reward_weights(env, c, len(base.OBJECTIVES))


def _with_reward_weights(env: EnvBase, c: dict, k: int) -> EnvBase:
    rw = dict(c.get("reward_weights") or {"mode": "dirichlet"})
    if rw.get("mode", "dirichlet") == "none":
        return env
    from torchrl.envs import TransformedEnv

    from pbrl.envs.reward_weights import RewardWeightTransform

    return TransformedEnv(
        env,
        RewardWeightTransform(
            mode=rw.get("mode", "dirichlet"),
            weights=rw.get("weights"),
            seed=rw.get("seed"),
            num_objectives=k,
            spiked_fraction=float(rw.get("spiked_fraction") or 0.0),
            spiked_nu=float(rw.get("spiked_nu") or 4.0),
            spiked_top=rw.get("spiked_top"),
            alpha=float(rw.get("alpha") or 1.0),
        ),
    )


def _make_grid_env(task: str, c: dict, house: dict) -> EnvBase:
    from pbrl.envs.grid_env import GridNavigationEnv

    obs_mode = c.get("obs_mode", "state")
    if obs_mode != "state":
        raise ValueError(
            f"env.backend=grid renders nothing: it needs obs_mode=state, got {obs_mode!r} "
            "(use env.backend=sapien for camera observations)"
        )
    if house.get("source", "procedural") != "procedural":
        raise ValueError("env.backend=grid builds procedural houses only (house.source=procedural)")
    kw = dict(
        num_envs=int(c.get("num_envs", 1)),
        house_preset=house.get("preset", "procthor"),
        house_split=house.get("split", "train"),
        house_seeds=house.get("seeds"),
        house_change_every=int(house.get("change_every", 10)),
        house_pool=house.get("pool"),
        max_steps=int(c.get("max_steps", 500)),
        objectives=c.get("objectives"),
        seed=None if c.get("seed") is None else int(c["seed"]),
    )
    for k in (
        "mirror_probability",
        "visibility_distance",
        "visible_pixel_fraction",
        "success_distance",
        "occlusion_rays",
        "round_parts",
    ):
        if c.get(k) is not None:
            kw[k] = c[k]
    if task == "objectnav" and c.get("goal_categories") is not None:
        kw["goal_categories"] = list(c["goal_categories"])
    if task == "fleenav" and c.get("weighted_distance") is not None:
        kw["weighted_distance"] = bool(c["weighted_distance"])
    return GridNavigationEnv(task, **kw)


def _make_mo_gym_env(c: dict) -> EnvBase:
    """``task: mo_gym, env_id: <MO-Gymnasium id>``: a standard MORL benchmark with the same transform, so
    the weight-conditioned trainer can be checked off our houses (vector reward → ``sub_rewards``)."""
    from torchrl.envs import TransformedEnv
    from torchrl.envs.libs.gym import MOGymEnv

    from pbrl.envs.reward_weights import RewardWeightTransform

    if not c.get("env_id"):
        raise ValueError("task 'mo_gym' needs env_id (an MO-Gymnasium id such as 'minecart-v0')")
    try:
        import mo_gymnasium  # noqa: F401
    except ImportError as e:
        raise ImportError("task 'mo_gym' needs MO-Gymnasium: pip install mo-gymnasium") from e
    env = MOGymEnv(env_name=c["env_id"])
    if c.get("seed") is not None:
        env.set_seed(int(c["seed"]))
    rw = dict(c.get("reward_weights") or {"mode": "dirichlet"})
    return TransformedEnv(
        env,
        RewardWeightTransform.for_mo_gymnasium(
            mode=rw.get("mode", "dirichlet"), weights=rw.get("weights"), seed=rw.get("seed")
        ),
    )
