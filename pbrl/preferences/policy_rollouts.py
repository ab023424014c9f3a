"""Trajectories of the promptable policy for comparison queries: weights → summed sub-rewards r(τ).

The comparison learners see a trajectory only through r(τ) = Σ_t r_t ∈ R^K. :class:`PolicyRollouts`
is the *rollout* function of :mod:`pbrl.preferences.sessions` backed by the real environment: one
episode of the policy per requested weight vector, run by the evaluation's
:class:`~pbrl.evaluation.rollout.EpisodeRunner` (fixed w for the episode, seeded resets).

``pool_size`` trades fidelity for time: the policy is rolled out once at ``pool_size`` weights
drawn uniformly from Δ_K, and a request for w returns the pool trajectory whose prompt is nearest
to w (Euclidean), so a long session (pairwise N = 500 needs 1,000 trajectories) costs
``pool_size`` episodes. Without a pool every request is a fresh episode. A batched runner
(``num_envs`` > 1) rolls out the pool, and each request's weights, ``num_envs`` prompts at a time
(:meth:`~pbrl.evaluation.rollout.EpisodeRunner.run_each`).

``shared_start``: the two sides of a comparison start the same episode (house, goal, start pose):
a pair shares one start, and row j of the first group shares one with row j of the second (the rows
the group rule pairs), a new start per pair. Their sub-reward sums then differ only by what the
prompts make the policy do, not by where the episodes began, which is the difference a label is
meant to be about (with random starts the start-to-start spread is 2-45x the prompt-to-prompt one on
the trained policy, benchmarks/RESULTS.md). Needs a runner batched to the call's size and no pool.

``units`` (K,) multiplies every summed sub-reward vector before anyone sees it: the policy's
training-reward units (:meth:`pbrl.training.checkpoint.PolicyBundle.objective_units`), in which a
prompt w weighs the objectives, so that the user's w* and the inferred w mean what a prompt means.
"""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from pbrl.modules.simplex import sample_dirichlet


class PolicyRollouts:
    """``rollouts(weights (n, K)) -> (n, K)`` summed sub-rewards of policy episodes (see module docstring)."""

    def __init__(
        self,
        runner,
        *,
        seed: int = 0,
        pool_size: int | None = None,
        progress: bool = True,
        shared_start: bool = False,
        units=None,
    ):
        self.runner, self.seed, self.episodes = runner, int(seed), 0
        self.objectives = tuple(runner.objectives)
        self.units = np.ones(len(self.objectives)) if units is None else np.asarray(units, dtype=np.float64)
        if self.units.shape != (len(self.objectives),) or not np.all(np.isfinite(self.units) & (self.units >= 0)):
            raise ValueError(f"units must be {len(self.objectives)} finite numbers >= 0, got {units}")
        self.shared_start = bool(shared_start)
        if self.shared_start and pool_size is not None:
            raise ValueError("shared_start rolls out every query from its own start: it cannot use a trajectory pool")
        self.pool_weights = self.pool_returns = None
        if pool_size is not None:
            if pool_size < 2:
                raise ValueError("a trajectory pool needs at least two episodes")
            self.pool_weights = sample_dirichlet(len(self.objectives), pool_size, rng=self.seed)
            bar = tqdm(total=pool_size, desc="trajectory pool", unit="episode", disable=not progress, leave=False)
            returns, step = [], max(1, getattr(runner, "batch_size", 1))
            for start in range(0, pool_size, step):  # a batched env rolls out `step` prompts at once
                returns.append(self._episodes(self.pool_weights[start : start + step]))
                bar.update(len(returns[-1]))
            bar.close()
            self.pool_returns = np.concatenate(returns)

    def _episodes(self, w: np.ndarray) -> np.ndarray:
        """(n, K) summed sub-rewards of one episode per row of ``w``, in one batch of the runner."""
        w = np.asarray(w, dtype=np.float32)
        if self.shared_start:
            results = self.runner.run_each(w, seed=self.seed + self.episodes, shared_start=True)
        elif len(w) == 1 or not hasattr(self.runner, "run_each"):
            results = [self.runner.run(row, 1, seed=self.seed + self.episodes + i)[0] for i, row in enumerate(w)]
        else:
            results = self.runner.run_each(w, seed=self.seed + self.episodes)
        r = np.array([[res.sub_rewards[k] for k in self.objectives] for res in results])
        if not np.all(np.isfinite(r)):
            raise ValueError(f"episodes from {self.episodes} returned non-finite sub-rewards {r.tolist()}")
        self.episodes += len(w)
        return r * self.units

    def query(self, weights_first, weights_second) -> tuple[np.ndarray, np.ndarray]:
        """The two groups (M, K) of one group query: their summed sub-rewards; with ``shared_start``
        row j of both groups from one start (the sessions call this when the rollout function has it)."""
        w1, w2 = np.atleast_2d(weights_first), np.atleast_2d(weights_second)
        if not self.shared_start:
            return self(w1), self(w2)
        pairs = np.stack([self(np.stack([a, b])) for a, b in zip(w1, w2)])  # (M, 2, K)
        return pairs[:, 0], pairs[:, 1]

    def queries(self, pairs) -> list[tuple[np.ndarray, np.ndarray]]:
        """Several group queries' ``(weights_first, weights_second)``: every row in one call (one
        batch where the runner is that large), unless ``shared_start`` pairs their starts."""
        if self.shared_start:
            return [self.query(a, b) for a, b in pairs]
        groups = [np.atleast_2d(g) for pair in pairs for g in pair]
        r = self(np.concatenate(groups))
        ends = np.cumsum([len(g) for g in groups])
        parts = np.split(r, ends[:-1])
        return [(parts[2 * i], parts[2 * i + 1]) for i in range(len(pairs))]

    def __call__(self, weights) -> np.ndarray:
        w = np.asarray(weights, dtype=np.float64)
        single = w.ndim == 1
        w = np.atleast_2d(w)
        if w.shape[-1] != len(self.objectives):
            raise ValueError(f"weights have K={w.shape[-1]} but the policy has K={len(self.objectives)} objectives")
        if self.pool_returns is None:
            r = self._episodes(w)
        else:
            nearest = np.argmin(((w[:, None, :] - self.pool_weights[None]) ** 2).sum(-1), axis=1)
            r = self.pool_returns[nearest]
        return r[0] if single else r
