"""Simulated users: a person with fixed true reward weights w* ∈ Δ_K (paper Sec. 3.3 assumption).

* Pairwise labels follow Bradley–Terry with rationality β: P(τ1 ≻ τ2) = σ(β w*ᵀ(r(τ1) − r(τ2)))
  (β → ∞: a perfectly rational user; β = 1: the paper's model). With ``skip_margin`` > 0 the user
  skips near-ties, |w*ᵀ(r(τ1) − r(τ2))| < skip_margin, as the paper lets humans do.
* Group labels follow Supplementary A: the j-th rollouts of the two groups are compared by
  Bradley–Terry; a group is preferred when it wins at least αM of the M pairs; otherwise the user
  cannot tell the groups apart and skips.
* Demonstrations need the promptable policy: :meth:`SimulatedUser.demonstrate` calls a
  :class:`DemonstrationHook` (e.g. a rollout of the frozen policy conditioned on w*) supplied by
  the caller; this module does not fake one.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from pbrl.modules.simplex import validate_weights
from pbrl.preferences.bradley_terry import required_count
from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP, validate_sub_rewards


class DemonstrationHook(Protocol):
    """Produces a demonstration of behaviour under the given reward weights (e.g. a policy rollout)."""

    def __call__(self, weights: np.ndarray) -> Any:  # pragma: no cover - protocol
        ...


class SimulatedUser:
    """A user with true weights w* who labels comparisons (see module docstring)."""

    def __init__(
        self,
        true_weights,
        *,
        rationality: float = 1.0,
        skip_margin: float = 0.0,
        alpha: float = 2 / 3,
        objectives: tuple[str, ...] | None = None,
        seed: int | None = None,
    ):
        k = len(objectives) if objectives is not None else None
        self.true_weights = validate_weights(true_weights, k, name="true weights")
        if not rationality > 0 or not np.isfinite(rationality):
            raise ValueError(f"rationality β must be positive and finite, got {rationality}")
        if skip_margin < 0:
            raise ValueError("skip_margin must be ≥ 0")
        required_count(2, alpha)  # validates α ∈ (1/2, 1]
        self.rationality = float(rationality)
        self.skip_margin = float(skip_margin)
        self.alpha = float(alpha)
        self.objectives = objectives
        self.rng = np.random.default_rng(seed)

    @property
    def num_objectives(self) -> int:
        return self.true_weights.shape[0]

    def utility(self, sub_rewards) -> np.ndarray:
        """w*ᵀ r(τ) for sub-reward vectors (..., K)."""
        r = np.asarray(sub_rewards, dtype=np.float64)
        if r.shape[-1] != self.num_objectives:
            raise ValueError(f"sub-rewards have K={r.shape[-1]} but the user has K={self.num_objectives} weights")
        if not np.all(np.isfinite(r)):
            raise ValueError("sub-rewards contain non-finite values (NaN or inf)")
        return r @ self.true_weights

    def preference_probability(self, r_first, r_second) -> np.ndarray:
        """P(τ1 ≻ τ2) = σ(β w*ᵀ(r(τ1) − r(τ2))) (row-wise)."""
        z = self.rationality * (self.utility(r_first) - self.utility(r_second))
        return 0.5 * (1.0 + np.tanh(0.5 * z))

    def label_pairs(self, r_first, r_second) -> np.ndarray:
        """Labels (1 / 0 / −1 skip) for N pairs given as two (N, K) arrays."""
        r1 = validate_sub_rewards(r_first, "sub_rewards_first", ndim=2, num_objectives=self.num_objectives)
        r2 = validate_sub_rewards(r_second, "sub_rewards_second", ndim=2, num_objectives=self.num_objectives)
        p = self.preference_probability(r1, r2)
        y = np.where(self.rng.random(p.shape) < p, PREFER_FIRST, PREFER_SECOND)
        if self.skip_margin > 0:
            tie = np.abs(self.utility(r1) - self.utility(r2)) < self.skip_margin
            y = np.where(tie, SKIP, y)
        return y.astype(np.int64)

    def label_pair(self, r_first, r_second) -> int:
        """Label of one pair of sub-reward vectors (K,)."""
        return int(self.label_pairs(np.reshape(r_first, (1, -1)), np.reshape(r_second, (1, -1)))[0])

    def label_groups(self, group_first, group_second) -> int:
        """Supplementary A's group label for two (M, K) groups of rollouts (paired by row)."""
        g1 = validate_sub_rewards(group_first, "group_first", ndim=2, num_objectives=self.num_objectives)
        g2 = validate_sub_rewards(group_second, "group_second", ndim=2, num_objectives=self.num_objectives)
        if g1.shape != g2.shape:
            raise ValueError(f"the two groups differ in shape: {g1.shape} vs {g2.shape}")
        m = g1.shape[0]
        wins = int(np.sum(self.rng.random(m) < self.preference_probability(g1, g2)))
        need = required_count(m, self.alpha)
        if wins >= need:
            return PREFER_FIRST
        if m - wins >= need:
            return PREFER_SECOND
        return SKIP

    def demonstrate(self, rollout: DemonstrationHook | None) -> Any:
        """A demonstration of w*: the caller's policy rollout conditioned on the true weights."""
        if rollout is None:
            raise RuntimeError(
                "a simulated demonstration needs a DemonstrationHook (a rollout of the "
                "promptable policy); none was given"
            )
        return rollout(self.true_weights.copy())
