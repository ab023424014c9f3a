"""The policy the web interface shows: loaded from a checkpoint, or randomly initialised.

All simulation runs on one thread (SAPIEN scenes are used from the thread that built them):
:meth:`PolicyRunner.call` queues a function for that thread and waits for it, so rollouts of the
comparison flow and key presses of the demonstration flow interleave step by step instead of
racing on the renderer. Two envs live on that thread: one for rollouts of the policy and one the
person drives.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from pbrl.configs import merged, to_plain


@dataclass
class Trajectory:
    """One rollout of the policy at fixed weights: what the page shows and the learners read."""

    weights: np.ndarray  # (K,) reward weights the policy was conditioned on
    episode_seed: int
    frames: np.ndarray  # (T + 1, H, W, 3) uint8 agent-view frames
    path: np.ndarray  # (T + 1, 2) x, y in metres
    sub_rewards: np.ndarray  # (K,) summed over the episode, r(τ) of Sec. 3.3
    actions: np.ndarray  # (T,)
    episode: TensorDictBase  # the env.rollout TensorDict [1, T]
    house: Any
    goal: str | None = None
    info: dict = field(default_factory=dict)


@dataclass
class ServedPolicy:
    """What ``pbrl serve`` runs: the actor-critic and how to build its env."""

    actor_critic: Any
    task: str
    objectives: tuple[str, ...]
    make_env: Callable[[], Any]
    checkpoint: str | None = None
    sha256: str | None = None
    step: int | None = None
    #: (K,) the learners read sub-reward sums in the policy's training-reward units
    #: (``PolicyBundle.objective_units``), so that a person's inferred w is a prompt of this policy;
    #: None: raw sums (a random policy, or one trained with normalised advantage columns)
    units: np.ndarray | None = None

    @property
    def randomly_initialised(self) -> bool:
        return self.checkpoint is None


def env_overrides(env_cfg) -> dict:
    """A config section as a plain dict with null entries dropped (the env section: ``make_env`` keys)."""
    return {k: v for k, v in to_plain(env_cfg).items() if v is not None}


def display_overrides(env_cfg: dict) -> dict:
    """What the page needs from an env beyond what the policy observes: camera frames (``rgb`` added
    to a ``state`` observation: ``rgb+state``), from the SAPIEN backend (a checkpoint trained on the
    render-free grid backend is shown in SAPIEN, which runs the same rules), one env on this machine
    (a GPU-trained checkpoint's ``num_envs``/``sim_backend`` are not reused). The policy reads its own
    keys only, so the extra ones change nothing it does."""
    out: dict = {"num_envs": 1, "sim_backend": None}
    obs = str(env_cfg.get("obs_mode") or "rgb")
    if "rgb" not in obs:
        out["obs_mode"] = "rgb+state" if obs == "state" else f"rgb+{obs}"
    if env_cfg.get("backend") not in (None, "sapien"):
        out["backend"] = "sapien"
        out["house"] = {"pool": None}  # a grid-backend option
    return out


def _units_or_none(bundle) -> np.ndarray | None:
    """The policy's training-reward units, or None (the env's sums) for a run without fixed units:
    what ``pbrl infer``'s default ``comparisons.units=auto`` reads."""
    try:
        return bundle.objective_units()
    except ValueError:  # normalised advantage columns: no fixed units, raw sums
        return None


def load_served_policy(checkpoint: str | None, env_cfg, model_cfg=None) -> ServedPolicy:
    """The checkpoint's policy (``load_policy``), or without one a randomly initialised policy on ``env_cfg``.
    Either way its env renders the camera for the page (:func:`display_overrides`)."""
    overrides = env_overrides(env_cfg)
    if checkpoint:
        from pbrl.training.checkpoint import load_policy

        bundle = load_policy(checkpoint)
        overrides.pop("task", None)  # the checkpoint decides the task
        overrides = merged(display_overrides(bundle.config["env"]), overrides)
        return ServedPolicy(
            bundle.actor_critic,
            bundle.task,
            tuple(bundle.objectives),
            lambda: bundle.make_env(**overrides),
            checkpoint=str(checkpoint),
            sha256=bundle.sha256,
            step=bundle.step,
            units=_units_or_none(bundle),
        )
    from pbrl.training.env_factory import build_actor_critic, make_policy_env

    # the same construction as load_policy, without loading weights
    torch.manual_seed(int(overrides.get("seed") or 0))
    overrides = merged(overrides, display_overrides(overrides))
    ac, objectives = build_actor_critic({"env": overrides, "model": env_overrides(model_cfg or {})})
    ac.eval().requires_grad_(False)
    return ServedPolicy(
        ac,
        overrides.get("task", "objectnav"),
        tuple(objectives),
        lambda: make_policy_env(overrides, ac.recurrent_state_primer()),
    )


class PolicyRunner:
    """Rolls the served policy out at given weights on the simulation thread; caches the rollouts.

    The cache keeps the ``cache_size`` most recently used rollouts (each holds its frames and episode
    TensorDict); an evicted rollout is rolled out again when asked for, to the same episode (the env
    and the policy's sampling are seeded by the episode seed).
    """

    def __init__(self, policy: ServedPolicy, cache_size: int = 256):
        if int(cache_size) < 1:
            raise ValueError(f"rollout_cache_size must be >= 1, got {cache_size}")
        self.policy = policy
        self.cache_size = int(cache_size)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pbrl-sim")
        self._envs: dict[str, Any] = {}
        self._cache: OrderedDict[tuple, Trajectory] = OrderedDict()
        self._cache_lock = threading.Lock()
        self._policy_operator = policy.actor_critic.get_policy_operator()

    @property
    def objectives(self) -> tuple[str, ...]:
        return self.policy.objectives

    @property
    def num_objectives(self) -> int:
        return len(self.policy.objectives)

    def call(self, fn: Callable, *args):
        """Run ``fn(*args)`` on the simulation thread and return its result."""
        return self._executor.submit(fn, *args).result()

    def env(self, name: str):
        """The env ``name`` ("rollout" or "demonstration"); only on the simulation thread."""
        if threading.current_thread().name.split("_")[0] != "pbrl-sim":
            raise RuntimeError("envs are used on the simulation thread only (PolicyRunner.call)")
        if name not in self._envs:
            self._envs[name] = self.policy.make_env()
        return self._envs[name]

    def target_categories(self) -> list[str]:
        """Goal index -> category name of the task (for recorded episode metadata)."""
        return self.call(lambda: list(self.env("rollout").base_env.env.target_categories))

    def _key(self, weights: np.ndarray, episode_seed: int) -> tuple:
        return (tuple(np.round(weights, 6).tolist()), int(episode_seed))

    def rollout(self, weights, episode_seed: int) -> Trajectory:
        """One episode of the policy at ``weights`` from the episode drawn by ``episode_seed`` (cached)."""
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        if w.shape[0] != self.num_objectives or np.any(w < -1e-9) or abs(w.sum() - 1.0) > 1e-6:
            raise ValueError(
                f"weights must be {self.num_objectives} non-negative numbers summing to 1, got {w.tolist()}"
            )
        key = self._key(w, episode_seed)
        with self._cache_lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        traj = self.call(self._rollout, w, int(episode_seed))
        with self._cache_lock:
            self._cache[key] = traj
            self._cache.move_to_end(key)
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return traj

    def cached(self) -> int:
        """How many rollouts the cache holds now."""
        with self._cache_lock:
            return len(self._cache)

    def _rollout(self, w: np.ndarray, episode_seed: int) -> Trajectory:
        env = self.env("rollout")
        env.set_seed(episode_seed)
        td = env.reset()
        td["reward_weights"] = torch.as_tensor(w, dtype=torch.float32).reshape(td["reward_weights"].shape)
        torch.manual_seed(episode_seed)
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            ep = env.rollout(
                int(env.base_env.env.max_episode_steps),
                self._policy_operator,
                tensordict=td,
                auto_reset=False,
                break_when_any_done=True,
            )
        return trajectory_from_episode(ep, env, w, episode_seed)

    def close(self):
        def _close():
            for e in self._envs.values():
                e.close()
            self._envs.clear()

        try:
            self.call(_close)
        finally:
            self._executor.shutdown(wait=True)


def trajectory_from_episode(ep: TensorDictBase, env, weights, episode_seed: int) -> Trajectory:
    """A :class:`Trajectory` from an ``env.rollout``-shaped episode TensorDict ``[1, T]``."""
    ep0 = ep[0]
    frames = torch.cat([ep0["rgb"], ep0["next", "rgb"][-1:]]).numpy()
    pose = torch.cat([ep0["pose"], ep0["next", "pose"][-1:]]).numpy()
    base = env.base_env.env
    goal = None
    if "goal" in ep0.keys():
        goal = base.target_categories[int(ep0["goal"][0])]
    metrics = {k: float(ep0["next", k][-1]) for k in env.base_env.metric_keys}
    return Trajectory(
        weights=np.asarray(weights, dtype=np.float64),
        episode_seed=int(episode_seed),
        frames=frames,
        path=pose[:, :2].astype(np.float64),
        sub_rewards=ep0["next", "sub_rewards"].sum(0).double().numpy(),
        actions=ep0["action"].reshape(ep0.shape[0], -1).argmax(-1).numpy()
        if ep0["action"].ndim > 1
        else ep0["action"].numpy(),
        episode=ep,
        house=base.houses[0],
        goal=goal,
        info={"metrics": metrics},
    )
