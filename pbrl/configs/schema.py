"""Hydra structured configs (dataclass schemas) for the config groups whose keys and types are
fixed: composing a config checks every key and value against them (an unknown key or a value of
the wrong type is a composition error naming it). The values stay in the yaml files; a schema
holds only the names and types, so there is one place for each.

Registered in Hydra's ConfigStore when ``pbrl.configs`` is imported, which every composition of
the packaged configs does first (``pkg://pbrl.configs``)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any, get_type_hints

from omegaconf import MISSING


@dataclass
class PPOConfig:
    """``algo``: multi-objective PPO (``pbrl/configs/algo/ppo.yaml`` documents each entry)."""

    lr: float = MISSING
    lr_schedule: str = MISSING
    clip_epsilon: float = MISSING
    value_coef: float = MISSING
    value_loss: str = MISSING
    clip_value: Any = MISSING  # true | false | a number
    entropy_coef: float = MISSING
    entropy_coef_final: float | None = MISSING
    entropy_coef_schedule: Any = MISSING  # [[frames, coef], ...]
    epochs: int = MISSING
    minibatches: int = MISSING
    max_grad_norm: float = MISSING
    gamma: float = MISSING
    lmbda: float = MISSING
    time_limit_terminal: bool = MISSING
    normalize_advantage: Any = MISSING  # batch | prompt | minibatch | none | true | false
    reward_scale: float = MISSING
    objective_scales: Any = MISSING  # null | [K numbers] | {objective: number}
    objective_scale_schedule: Any = MISSING  # [[frames, factor], ...]
    objective_advantage_norm: bool = MISSING
    objective_advantage_gains: Any = MISSING  # null | [K numbers] | {objective: number}
    relabel_fraction: float = MISSING
    rollout_length: int = MISSING
    rollout_schedule: Any = MISSING  # [[frames, length], ...]
    teachers: Any = MISSING  # {objective: checkpoint}
    teacher_min_weight: float = MISSING
    teacher_blend: bool = MISSING
    teacher_blend_power: float = MISSING
    teacher_sharpen: float = MISSING
    teacher_fade: Any = MISSING  # a number | {objective: number}
    teacher_guide: Any = MISSING  # a number | {objective: number}
    teacher_base: Any = MISSING  # null | checkpoint
    teacher_base_prompt: str = MISSING  # teacher | sample
    teacher_coef_schedule: Any = MISSING  # [[frames, coef], ...]


@dataclass
class HouseConfig:
    """``env.house``: the houses an env draws from (``pbrl/configs/house/*.yaml``)."""

    preset: str = MISSING  # procthor | robothor | small
    split: str = MISSING  # train | val | test
    change_every: int = MISSING  # episodes per house
    source: str | None = None  # procedural (default) | ai2thor
    seeds: Any = None  # a list of house seeds instead of the split
    pool: int | None = None  # grid backend: houses kept in memory, cycled


@dataclass
class RewardWeightsConfig:
    """``env.reward_weights``: the prompt w of each episode (``RewardWeightTransform``)."""

    mode: str = MISSING  # dirichlet | fixed | list | none
    weights: Any = None  # fixed: K numbers; list: rows of K numbers
    seed: int | None = None
    spiked_fraction: float | None = None  # share of training prompts that prioritise one objective
    spiked_nu: float | None = None
    spiked_top: Any = None  # [low, high]: spiked prompts' top weight ~ U(low, high), the others equal (not nu)
    alpha: float | None = None  # Dirichlet concentration (default 1)


def _objectives_schema():
    """``env.objectives``: every entry of ``ObjectiveConfig`` (``pbrl/configs/objectives.py``: names and
    types read from it, one place), each null by default (the env's own default), so
    ``env.objectives.<entry>=...`` needs no ``+`` and a misspelt entry is a composition error naming it."""
    from pbrl.configs.objectives import ObjectiveConfig

    hints = get_type_hints(ObjectiveConfig)
    return make_dataclass("ObjectivesConfig", [(f.name, hints[f.name] | None, None) for f in fields(ObjectiveConfig)])


ObjectivesConfig = _objectives_schema()


@dataclass
class EnvConfig:
    """``env`` of ``pbrl train``: the env the policy trains in (``pbrl.envs.torchrl_env.make_env``).

    Entries left null take the env's own default; ``objectives`` has the entries of
    ``ObjectiveConfig`` (``pbrl/configs/objectives.py``), which holds their defaults and checks
    their values."""

    task: str = MISSING  # objectnav | fleenav | mo_gym
    num_envs: int = MISSING
    max_steps: int = MISSING
    house: HouseConfig = field(default_factory=HouseConfig)
    reward_weights: RewardWeightsConfig = field(default_factory=RewardWeightsConfig)
    objectives: ObjectivesConfig = field(default_factory=ObjectivesConfig)
    backend: str | None = None  # sapien | grid
    obs_mode: str | None = None  # rgb | rgbd | state | rgb+state
    resolution: int | None = None
    sim_backend: str | None = None
    mirror_probability: float | None = None
    randomize_materials: float | None = None
    visibility_distance: float | None = None
    visible_pixel_fraction: float | None = None
    occlusion_rays: int | None = None  # backend grid: occlusion rays per side of an object face (1 | 2 | 4)
    round_parts: str | None = None  # backend grid: round parts as their bbox | equal_area square
    success_distance: float | None = None
    goal_categories: list[str] | None = None
    weighted_distance: bool | None = None
    seed: int | None = None
    env_id: str | None = None  # task mo_gym: the MO-Gymnasium id
    ai2thor_dataset: str | None = None


def field_names(schema) -> frozenset[str]:
    return frozenset(f.name for f in fields(schema))


def check_known_keys(keys, known, what: str) -> None:
    """``keys`` of a plain-dict config section must be among ``known``; else an error naming them."""
    unknown = set(keys) - set(known)
    if unknown:
        raise ValueError(f"unknown {what} key(s) {sorted(unknown)}; known: {sorted(known)}")


def register() -> None:
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(group="algo", name="ppo_schema", node=PPOConfig)
    cs.store(group="schema", name="env", node=EnvConfig)
