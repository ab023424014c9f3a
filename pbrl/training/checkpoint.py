"""Training checkpoints: atomic save, resume, and loading a frozen policy for evaluation/inference.

A checkpoint is one ``torch.save`` file holding the model and optimiser states, the step counters,
the RNG states and the resolved training config (from which the policy is rebuilt). Files are
written to a temporary name and renamed, so a process killed mid-write leaves the previous
checkpoint intact.
"""

from __future__ import annotations

import hashlib
import os
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT = "pbrl-checkpoint"
VERSION = 1
LAST = "last.pt"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here: wrong file, another task, another architecture."""


# ----------------------------------------------------------------------------- RNG
def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


# ----------------------------------------------------------------------------- save / load
def architecture(model: torch.nn.Module) -> dict[str, tuple[int, ...]]:
    """Parameter/buffer names and shapes: what must match for a state dict to load."""
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def save_checkpoint(path: str | Path, *, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None,
                    counters: dict, config: dict, extra: dict | None = None) -> Path:
    """Write a checkpoint atomically (temporary file + rename) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "format": FORMAT,
        "version": VERSION,
        "model": model.state_dict(),
        "architecture": architecture(model),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "counters": dict(counters),
        "rng": rng_state(),
        "config": config,
        "extra": extra or {},
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint; a missing file, a file that is not a pbrl checkpoint, or a newer format is an error."""
    path = Path(path)
    if path.is_dir():
        path = path / LAST
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as e:  # torch raises several types for a corrupt/foreign file
        raise CheckpointError(f"{path} is not a readable checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a pbrl checkpoint (no '{FORMAT}' header)")
    if state.get("version", 0) > VERSION:
        raise CheckpointError(f"{path} has checkpoint format {state['version']}; this pbrl reads up to {VERSION}")
    state["path"] = str(path)
    return state


def check_compatible(state: dict, model: torch.nn.Module, *, task: str | None = None) -> None:
    """Raise :class:`CheckpointError` naming what differs when ``state`` cannot load into ``model``."""
    where = state.get("path", "checkpoint")
    saved_task = state.get("config", {}).get("env", {}).get("task")
    if task is not None and saved_task is not None and saved_task != task:
        raise CheckpointError(f"{where} was trained on task {saved_task!r}, not {task!r}")
    want, have = architecture(model), {k: tuple(v) for k, v in state["architecture"].items()}
    missing = sorted(set(want) - set(have))
    unexpected = sorted(set(have) - set(want))
    shapes = sorted(k for k in set(want) & set(have) if want[k] != have[k])
    if missing or unexpected or shapes:
        saved_model = state.get("config", {}).get("model", {})
        parts = []
        if missing:
            parts.append(f"missing {missing[:4]}{' …' if len(missing) > 4 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:4]}{' …' if len(unexpected) > 4 else ''}")
        if shapes:
            parts.append("shape of " + ", ".join(f"{k} {have[k]} vs {want[k]}" for k in shapes[:4]))
        raise CheckpointError(f"{where} is another architecture (saved model config {saved_model}): " + "; ".join(parts))


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ----------------------------------------------------------------------------- frozen policies
@dataclass
class PolicyBundle:
    """A trained policy with what is needed to run it: its config, task, objectives and env factory."""

    actor_critic: Any
    config: dict
    task: str
    objectives: list[str]
    step: int
    sha256: str
    path: str
    _primer: Any = field(default=None, repr=False)

    def env_config(self, **overrides) -> dict:
        """The checkpoint's env config with ``overrides`` (nested dicts merge), for evaluation rollouts."""
        cfg = _merged(self.config["env"], overrides)
        cfg.setdefault("reward_weights", {"mode": "dirichlet"})
        return cfg

    def make_env(self, **env_overrides):
        """The TorchRL env (with InitTracker and this policy's recurrent-state primer)."""
        from pbrl.training.env_factory import make_policy_env

        return make_policy_env(self.env_config(**env_overrides), self.actor_critic.recurrent_state_primer())


def _merged(base: dict, overrides: dict) -> dict:
    out = dict(base)
    for k, v in overrides.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_policy(path: str | Path, map_location: str | torch.device = "cpu") -> PolicyBundle:
    """Rebuild the actor-critic from a checkpoint's config and load its weights (eval mode, no grad)."""
    from pbrl.training.env_factory import build_actor_critic

    state = load_checkpoint(path, map_location)
    cfg = state["config"]
    actor_critic, objectives = build_actor_critic(cfg)
    check_compatible(state, actor_critic)
    actor_critic.load_state_dict(state["model"])
    actor_critic.eval().requires_grad_(False)
    return PolicyBundle(actor_critic=actor_critic, config=cfg, task=cfg["env"]["task"], objectives=list(objectives),
                        step=int(state["counters"].get("frames", 0)), sha256=file_sha256(state["path"]),
                        path=state["path"])
