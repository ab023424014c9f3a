"""Reward weights from demonstrations (paper Sec. 3.3, "Human Demonstrations", Eq. 1).

Given demonstrations τ_h = (s_1, a_1, …, s_T, a_T), the weights are those under which the frozen
promptable policy makes the demonstrated actions most likely:

    ŵ = argmin_{w ∈ Δ_K} L_demo(w; τ_h),   L_demo(w; τ_h) = −Σ_t log π(a_t | s_t; w).        (Eq. 1)

w is parameterised as softmax(θ), θ ∈ R^K, and θ is fitted with Adam from several starts, one of
them the uniform vector [1/K, …, 1/K] (θ = 0), the others Dirichlet(1) draws; the estimate is the
average of the starts' results and their spread (std) is its uncertainty, as the paper averages
"the results from diverse initial conditions".

Cost: the visual features do not depend on w, so the observation part of the policy (visual
encoder + goal fusion, ``actor_critic.get_observation_operator()``) runs once per demonstration;
each optimisation step re-runs only weight encoder → GRU → actor
(``actor_critic.get_weight_conditioned_policy_operator()``) over the whole time axis at once
(TorchRL recurrent mode, ``is_init`` true at t = 0), batched over demonstrations and starts as a
``[starts, demonstrations, time]`` tensordict. ``precompute_visual=False`` runs the full policy
every step instead (same loss; the benchmark measures the difference).

Demonstrations are TensorDicts of one episode ``[T]`` or several ``[B, T]`` (what ``env.rollout``
returns) holding the policy's observation keys and ``action``; a recorded ``recurrent_state`` is
ignored (it depends on the demonstrator's w), ``is_init`` is derived from ``done`` when absent.
:class:`PolicyDemonstrator` produces them by rolling out the policy at given weights with the
evaluation's :class:`~pbrl.evaluation.rollout.EpisodeRunner` (the simulated user's demonstration
hook), optionally through :class:`NoisyPolicy`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase, pad_sequence
from torchrl.modules import set_recurrent_mode
from tqdm.auto import tqdm

from pbrl.preferences.estimate import WeightEstimate

__all__ = ["DemonstrationLearner", "NoisyPolicy", "PolicyDemonstrator", "demonstration_episodes"]


def _flag(td: TensorDictBase, key) -> torch.Tensor | None:
    v = td.get(key, None)
    return None if v is None else v.reshape(td.shape[0], -1)[:, 0].bool()


def demonstration_episodes(demonstrations) -> list[TensorDictBase]:
    """Split demonstrations into a list of one-episode ``[T]`` tensordicts, each with ``is_init``.

    Accepts a TensorDict ``[T]`` or ``[B, T]``, or an iterable of those (e.g. episodes read from
    MCAP). ``is_init`` is kept when recorded; otherwise it is true at t = 0 and after each ``done``.
    """
    if isinstance(demonstrations, TensorDictBase):
        demonstrations = [demonstrations]
    if not isinstance(demonstrations, Iterable):
        raise TypeError(
            f"demonstrations must be a TensorDict or an iterable of TensorDicts, got {type(demonstrations).__name__}"
        )
    episodes = []
    for i, td in enumerate(demonstrations):
        if not isinstance(td, TensorDictBase):
            raise TypeError(f"demonstration {i} is a {type(td).__name__}, not a TensorDict")
        if td.ndim == 1:
            rows = [td]
        elif td.ndim == 2:
            rows = list(td.unbind(0))
        else:
            raise ValueError(f"demonstration {i} has batch shape {tuple(td.shape)}; expected [T] or [B, T]")
        for row in rows:
            if row.shape[0] == 0:
                raise ValueError(f"demonstration {i} has no time steps")
            row = row.clone(recurse=False)
            is_init = _flag(row, "is_init")
            if is_init is None:
                done = _flag(row, ("next", "done"))
                is_init = torch.zeros(row.shape[0], dtype=torch.bool)
                if done is not None:
                    is_init[1:] = done[:-1]
            is_init = is_init.clone()
            is_init[0] = True  # the demonstration starts an episode: zero hidden state
            row.set("is_init", is_init.reshape(-1, 1))
            episodes.append(row)
    if not episodes:
        raise ValueError("empty dataset: demonstration weight inference needs at least one demonstration")
    return episodes


class DemonstrationLearner:
    """``fit(demonstrations) -> WeightEstimate`` by minimising Eq. 1 through a frozen policy.

    Args:
        actor_critic: the frozen :class:`~pbrl.modules.actor_critic.PromptableActorCritic`
            (e.g. ``load_policy(path).actor_critic``); its parameters are not changed.
        num_starts: Adam starts; the first is uniform, the others Dirichlet(1) draws.
        max_steps, lr: Adam iterations and step size on θ (w = softmax(θ)).
        tolerance, patience: stop when no start's mean per-step loss moved by more than
            ``tolerance`` for ``patience`` consecutive steps ("until the loss converges").
        precompute_visual: compute the visual embedding once (default) or run the full policy
            at every step (the slow reference path).
        objectives: objective names attached to the estimate.
    """

    def __init__(
        self,
        actor_critic,
        *,
        num_starts: int = 5,
        max_steps: int = 300,
        lr: float = 0.1,
        tolerance: float = 1e-5,
        patience: int = 10,
        precompute_visual: bool = True,
        objectives: Sequence[str] | None = None,
        seed: int | None = 0,
        progress: bool = True,
    ):
        if num_starts < 1:
            raise ValueError("num_starts must be ≥ 1")
        if max_steps < 1 or not lr > 0:
            raise ValueError("max_steps must be ≥ 1 and lr > 0")
        self.actor_critic = actor_critic
        self.num_objectives = int(actor_critic.config["resolved"]["num_objectives"])
        self.num_actions = int(actor_critic.config["resolved"]["num_actions"])
        if objectives is not None and len(objectives) != self.num_objectives:
            raise ValueError(f"{len(objectives)} objective names given for a policy with K={self.num_objectives}")
        self.objectives = tuple(objectives) if objectives is not None else None
        self.num_starts, self.max_steps, self.lr = int(num_starts), int(max_steps), float(lr)
        self.tolerance, self.patience = float(tolerance), int(patience)
        self.precompute_visual = precompute_visual
        self.seed = seed
        self.progress = progress
        self.observation_operator = actor_critic.get_observation_operator()
        self.weight_conditioned_policy = actor_critic.get_weight_conditioned_policy_operator()
        self.full_policy = actor_critic.get_policy_operator()
        keys = actor_critic.config["keys"]
        self.action_key, self.weights_key = keys["action"], keys["reward_weights"]
        self.observation_keys = list(dict.fromkeys(self.observation_operator.in_keys))

    # ---------------------------------------------------------------- data
    def prepare(self, demonstrations) -> TensorDict:
        """Validated, padded ``[B, T]`` batch of demonstrations: observations, ``is_init``,
        ``action`` (indices), ``mask`` (true on real steps), and – when precomputing – the
        ``visual_embedding`` instead of the raw observations."""
        episodes = demonstration_episodes(demonstrations)
        kept = []
        for i, ep in enumerate(episodes):
            self._check_episode(i, ep)
            action = ep.get(self.action_key)
            if action.ndim == 2:  # one-hot actions → indices
                action = action.argmax(-1)
            td = ep.select(*self.observation_keys, "is_init")
            td.set("action_index", action.long().reshape(-1))
            td.set("mask", torch.ones(ep.shape[0], dtype=torch.bool))
            if self.precompute_visual:
                with torch.no_grad():
                    td = self.observation_operator(td).exclude(*self.observation_keys, "visual_features")
                if not bool(torch.isfinite(td.get("visual_embedding")).all()):
                    raise ValueError(f"demonstration {i}: the policy's visual embedding is not finite")
            kept.append(td)
        return pad_sequence(kept)

    def _check_episode(self, i: int, ep: TensorDictBase) -> None:
        present = set(ep.keys(True, True))
        missing = [k for k in [*self.observation_keys, self.action_key] if k not in present]
        if missing:
            raise ValueError(
                f"demonstration {i} lacks {missing} needed by the policy (it has {sorted(map(str, present))}); "
                "were these demonstrations recorded for another task or observation mode?"
            )
        w = ep.get(self.weights_key, None)
        if w is not None and w.shape[-1] != self.num_objectives:
            raise ValueError(
                f"demonstration {i} was recorded with K={w.shape[-1]} objectives ({self.weights_key!r}) "
                f"but the policy has K={self.num_objectives}"
            )
        for key in self.observation_keys:
            v = ep.get(key)
            if v.is_floating_point() and not bool(torch.isfinite(v).all()):
                t = int((~torch.isfinite(v)).reshape(v.shape[0], -1).any(-1).nonzero()[0])
                raise ValueError(
                    f"demonstration {i}: observation {key!r} has non-finite values (NaN or inf) at step {t}"
                )
        a = ep.get(self.action_key)
        if a.is_floating_point() and not bool(torch.isfinite(a).all()):
            raise ValueError(f"demonstration {i}: actions contain non-finite values")
        idx = a.argmax(-1) if a.ndim == 2 else a.reshape(-1)
        if a.ndim == 2 and a.shape[-1] != self.num_actions:
            raise ValueError(
                f"demonstration {i} has one-hot actions of size {a.shape[-1]}; the policy has {self.num_actions} actions"
            )
        if bool((idx < 0).any()) or bool((idx >= self.num_actions).any()):
            raise ValueError(
                f"demonstration {i} has actions outside [0, {self.num_actions}): "
                f"min {int(idx.min())}, max {int(idx.max())}"
            )

    # ---------------------------------------------------------------- Eq. 1
    def loss(self, weights: torch.Tensor, batch: TensorDict) -> torch.Tensor:
        """L_demo per start: −Σ_{b,t} log π(a_t | s_t; w_s) for weights ``[S, K]`` → ``[S]``.

        ``batch`` is :meth:`prepare`'s output; with precomputed features only weight encoder →
        GRU → actor run, otherwise the full policy.
        """
        s = weights.shape[0]
        td = batch.expand(s, *batch.shape)
        td = td.set(self.weights_key, weights[:, None, None, :].expand(*td.shape, weights.shape[-1]))
        policy = self.weight_conditioned_policy if "visual_embedding" in batch.keys() else self.full_policy
        with set_recurrent_mode(True):
            logits = policy.get_dist(td).logits
        log_pi = torch.log_softmax(logits, -1).gather(-1, td.get("action_index").unsqueeze(-1)).squeeze(-1)
        return -(log_pi * td.get("mask")).sum(dim=(1, 2))

    def start_weights(self) -> np.ndarray:
        """The starts: uniform first, then Dirichlet(1) draws."""
        k = self.num_objectives
        rng = np.random.default_rng(self.seed)
        rest = rng.dirichlet(np.ones(k), size=self.num_starts - 1) if self.num_starts > 1 else np.zeros((0, k))
        return np.concatenate([np.full((1, k), 1.0 / k), rest])

    def fit(self, demonstrations) -> WeightEstimate:
        batch = self.prepare(demonstrations)
        num_steps = int(batch.get("mask").sum())
        starts = self.start_weights()
        theta = torch.tensor(np.log(np.clip(starts, 1e-6, None)), dtype=torch.float32, requires_grad=True)
        opt = torch.optim.Adam([theta], lr=self.lr)
        previous, calm, history = None, 0, []
        bar = tqdm(
            range(self.max_steps), desc="demonstration: Eq. 1", unit="step", disable=not self.progress, leave=False
        )
        for _ in bar:
            per_start = self.loss(torch.softmax(theta, -1), batch) / num_steps  # mean NLL per step
            (grad,) = torch.autograd.grad(per_start.sum(), theta)
            if not bool(torch.isfinite(grad).all()):
                raise FloatingPointError("non-finite gradient of the demonstration loss; check the policy checkpoint")
            opt.zero_grad()
            theta.grad = grad
            opt.step()
            cur = per_start.detach()
            history.append(cur.numpy().copy())
            bar.set_postfix(nll=f"{float(cur.min()):.4f}")
            if previous is not None and float((cur - previous).abs().max()) < self.tolerance:
                calm += 1
                if calm >= self.patience:
                    break
            else:
                calm = 0
            previous = cur
        bar.close()
        with torch.no_grad():
            results = torch.softmax(theta, -1).double()
            final = (self.loss(results.float(), batch)).numpy()
            mean = results.mean(0)
            mean = (mean / mean.sum()).numpy()
            nll_mean = float(self.loss(torch.as_tensor(mean, dtype=torch.float32)[None], batch)[0])
        std = results.numpy().std(0)
        return WeightEstimate(
            weights=mean,
            method="demonstration",
            std=std,
            samples=results.numpy(),
            log_likelihood=-nll_mean,
            num_queries=int(batch.shape[0]),
            objectives=self.objectives,
            info={
                "start_weights": starts,
                "start_results": results.numpy(),
                "start_nll": final,
                "num_steps": num_steps,
                "adam_steps": len(history),
                "uniform_nll": float(np.asarray(history[0])[0] * num_steps) if history else math.nan,
                "precompute_visual": self.precompute_visual,
            },
        )


class NoisyPolicy:
    """A TensorDict policy whose action is replaced by a uniformly random one with probability
    ``action_noise`` (a simulated demonstrator who is not perfectly consistent)."""

    def __init__(self, policy, num_actions: int, action_noise: float, *, action_key="action", seed: int = 0):
        if not 0.0 <= action_noise <= 1.0:
            raise ValueError(f"action_noise must lie in [0, 1], got {action_noise}")
        self.policy, self.num_actions, self.action_noise, self.action_key = (
            policy,
            num_actions,
            action_noise,
            action_key,
        )
        self.gen = torch.Generator().manual_seed(seed)

    def reseed(self, seed: int) -> None:
        self.gen.manual_seed(int(seed))
        if hasattr(self.policy, "reseed"):
            self.policy.reseed(seed)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        a = td.get(self.action_key)
        one_hot = a.ndim > td.ndim
        idx = a.argmax(-1) if one_hot else a
        flip = torch.rand(idx.shape, generator=self.gen) < self.action_noise
        idx = torch.where(flip, torch.randint(0, self.num_actions, idx.shape, generator=self.gen), idx)
        return td.set(
            self.action_key,
            torch.nn.functional.one_hot(idx, self.num_actions).to(a.dtype) if one_hot else idx.to(a.dtype),
        )


class PolicyDemonstrator:
    """The simulated user's demonstration hook: one episode of the policy at the given weights.

    Wraps an :class:`~pbrl.evaluation.rollout.EpisodeRunner` (sampled actions, trajectories kept;
    build it on an env without reward weights of its own); the n-th call runs seed ``seed + n``.
    """

    def __init__(self, runner, *, seed: int = 0):
        if runner.deterministic or not runner.keep_trajectory:
            raise ValueError(
                "the demonstration runner needs sampled actions (deterministic=False) and keep_trajectory=True"
            )
        self.runner, self.seed, self.calls = runner, int(seed), 0

    def __call__(self, weights) -> TensorDictBase:
        (result,) = self.runner.run(np.asarray(weights, dtype=np.float32), 1, seed=self.seed + self.calls)
        self.calls += 1
        return result.trajectory
