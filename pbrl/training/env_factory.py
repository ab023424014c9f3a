"""Envs and models as training builds them, shared by training, evaluation and inference.

``make_policy_env`` is the task env (``pbrl.envs.torchrl_env.make_env``) plus what the recurrent
policy needs (``is_init`` from ``InitTracker`` and the GRU state primer); ``build_actor_critic``
rebuilds the promptable actor-critic of a training config from the env's specs.
"""

from __future__ import annotations

from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv

from pbrl.envs.torchrl_env import make_env
from pbrl.modules.actor_critic import PromptableActorCritic, make_actor_critic


def make_policy_env(env_cfg: dict, primer=None) -> EnvBase:
    """The env for a recurrent policy: ``make_env(env_cfg)`` + ``InitTracker`` (+ the recurrent primer)."""
    env = make_env(env_cfg)
    # a copy: appending sets the transform's parent, and the factory must stay picklable for workers
    transforms = [InitTracker()] + ([primer.clone()] if primer is not None else [])
    if isinstance(env, TransformedEnv):
        for t in transforms:
            env.append_transform(t)
        return env
    return TransformedEnv(env, Compose(*transforms))


def objective_names(env: EnvBase) -> list[str]:
    """The K objective names of an env (ours expose them; MO-Gymnasium ones are numbered)."""
    base = env.base_env if hasattr(env, "base_env") else env
    names = getattr(base, "objectives", None)
    if names:
        return list(names)
    k = int(env.observation_spec["reward_weights"].shape[-1])
    return [f"objective_{i}" for i in range(k)]


def build_actor_critic(cfg: dict) -> tuple[PromptableActorCritic, list[str]]:
    """The actor-critic of a resolved training config (``cfg['env']``, ``cfg['model']``) and its objectives."""
    env_cfg = dict(cfg["env"])
    env_cfg["num_envs"] = 1
    if env_cfg.get("task", "objectnav") in ("objectnav", "fleenav"):  # sizes from the config: no env is built
        from pbrl.envs.torchrl_env import navigation_specs

        obs_spec, action_spec, objectives = navigation_specs(env_cfg)
        return make_actor_critic(cfg["model"], obs_spec, action_spec), list(objectives)
    env = make_env(env_cfg)
    try:
        model = make_actor_critic(cfg["model"], env.observation_spec, env.action_spec)
        return model, objective_names(env)
    finally:
        env.close()
