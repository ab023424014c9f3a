"""Envs and models as training builds them, shared by training, evaluation and inference.

``make_policy_env`` is the task env (``pbrl.envs.torchrl_env.make_env``) plus what the recurrent
policy needs (:func:`with_recurrent_state`: ``is_init`` from ``InitTracker`` and the GRU state primer);
``build_actor_critic`` rebuilds the promptable actor-critic of a training config from the env's specs;
``untrained_policy`` is a randomly initialised one on a given env (a pipeline check before training).
"""

from __future__ import annotations

from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv

from pbrl.envs.torchrl_env import make_env
from pbrl.modules.actor_critic import PromptableActorCritic, make_actor_critic


def with_recurrent_state(env: EnvBase, primer=None) -> EnvBase:
    """``env`` + ``InitTracker`` (+ a copy of the recurrent primer): what a recurrent policy reads besides
    the observations. A ``TransformedEnv`` gets them appended; any other env (a ``ParallelEnv`` too) is wrapped."""
    # a copy: appending sets the transform's parent, and the primer of a factory must stay picklable for workers
    transforms = [InitTracker()] + ([primer.clone()] if primer is not None else [])
    if isinstance(env, TransformedEnv):
        for t in transforms:
            env.append_transform(t)
        return env
    return TransformedEnv(env, Compose(*transforms))


def make_policy_env(env_cfg: dict, primer=None) -> EnvBase:
    """The env for a recurrent policy: ``make_env(env_cfg)`` + :func:`with_recurrent_state`."""
    return with_recurrent_state(make_env(env_cfg), primer)


def untrained_policy(
    env: EnvBase, model_cfg: dict | None, num_objectives: int, *, seed: int | None = None
) -> tuple[EnvBase, PromptableActorCritic]:
    """A randomly initialised actor-critic (eval mode, no grad) for ``env`` (one without reward weights),
    and ``env`` with its recurrent state: the whole pipeline before any checkpoint exists.
    ``seed`` seeds torch's global RNG first, so the same seed gives the same weights."""
    import torch

    if seed is not None:
        torch.manual_seed(int(seed))
    ac = make_actor_critic(model_cfg or {}, env.observation_spec, env.action_spec, num_objectives=int(num_objectives))
    ac.eval().requires_grad_(False)
    return with_recurrent_state(env, ac.recurrent_state_primer()), ac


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
