"""The single-env gymnasium interface of a navigation task (numpy in, numpy out).

ManiSkill envs are batched (leading num_envs axis, torch tensors); this wrapper drops the batch axis
of a ``num_envs == 1`` env, seeds gymnasium's ``np_random`` in ``reset`` and passes
``gymnasium.utils.env_checker.check_env``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from pbrl.envs.tasks.navigation import HouseNavigationEnv


def _to_numpy(x):
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return x


class SingleEnvGymWrapper(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env: HouseNavigationEnv):
        if env.num_envs != 1:
            raise ValueError(f"SingleEnvGymWrapper needs num_envs == 1, got {env.num_envs}")
        self.env = env
        self.observation_space = env.single_observation_space
        self.action_space = env.single_action_space
        self.render_mode = "rgb_array"

    @property
    def unwrapped(self):
        return self.env

    def _obs(self, obs: dict) -> dict:
        out = {}
        for k, v in obs.items():
            v = _to_numpy(v)[0]
            space = self.observation_space[k]
            out[k] = np.int64(v) if isinstance(space, gym.spaces.Discrete) else v.astype(space.dtype, copy=False)
        return out

    @staticmethod
    def _info(info: dict) -> dict:
        return {
            k: (_to_numpy(v)[0] if isinstance(v, torch.Tensor) and v.ndim > 0 else _to_numpy(v))
            for k, v in info.items()
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return self._obs(obs), self._info(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(np.asarray([int(action)]))
        return (
            self._obs(obs),
            float(_to_numpy(reward)[0]),
            bool(_to_numpy(terminated)[0]),
            bool(_to_numpy(truncated)[0]),
            self._info(info),
        )

    def render(self):
        obs = self.env.get_obs()
        return _to_numpy(obs["rgb"])[0] if "rgb" in obs else None

    def close(self):
        self.env.close()


def make_gym_env(task: str = "objectnav", **kwargs) -> SingleEnvGymWrapper:
    """``make_gym_env("objectnav", obs_mode="rgb", house_preset="small")`` -> single-env gym env."""
    from pbrl.envs import TASK_IDS

    if task not in TASK_IDS:
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASK_IDS)}")
    env = gym.make(TASK_IDS[task], num_envs=1, **kwargs).unwrapped
    return SingleEnvGymWrapper(env)
