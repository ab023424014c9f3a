"""Hydra structured configs (dataclass schemas) for the config groups whose keys and types are
fixed: composing a config checks every key and value against them (an unknown key or a value of
the wrong type is a composition error naming it). The values stay in the yaml files; a schema
holds only the names and types, so there is one place for each.

Registered in Hydra's ConfigStore when ``pbrl.configs`` is imported, which every composition of
the packaged configs does first (``pkg://pbrl.configs``)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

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
    epochs: int = MISSING
    minibatches: int = MISSING
    max_grad_norm: float = MISSING
    gamma: float = MISSING
    lmbda: float = MISSING
    normalize_advantage: Any = MISSING  # batch | minibatch | none | true | false
    reward_scale: float = MISSING
    objective_scales: Any = MISSING  # null | [K numbers] | {objective: number}
    objective_scale_schedule: Any = MISSING  # [[frames, factor], ...]
    objective_advantage_norm: bool = MISSING
    relabel_fraction: float = MISSING
    rollout_length: int = MISSING
    rollout_schedule: Any = MISSING  # [[frames, length], ...]


def field_names(schema) -> frozenset[str]:
    return frozenset(f.name for f in fields(schema))


def register() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="algo", name="ppo_schema", node=PPOConfig)
