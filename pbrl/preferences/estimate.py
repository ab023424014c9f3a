"""The common interface of every weight learner: ``fit(data) -> WeightEstimate``.

Whatever the interaction (pairwise or group comparisons, a language instruction, later a
demonstration), a learner turns it into one point of Δ_K – the reward weights the promptable
policy is then conditioned on – and, where it can, an uncertainty around that point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pbrl.modules.simplex import validate_weights


@dataclass(frozen=True)
class WeightEstimate:
    """A predicted reward-weight vector on Δ_K and what is known about its uncertainty.

    ``std`` / ``covariance`` are the posterior standard deviation / covariance (Bayesian
    estimators only), ``samples`` the posterior draws they were computed from. ``method`` names
    the estimator ("mle", "posterior_mean", "language:icl+cot", …); ``info`` holds
    estimator-specific details (e.g. the constraints used, the raw LLM answer).
    """

    weights: np.ndarray
    method: str
    std: np.ndarray | None = None
    covariance: np.ndarray | None = None
    samples: np.ndarray | None = None
    log_likelihood: float | None = None
    num_queries: int = 0
    num_skipped: int = 0
    objectives: tuple[str, ...] | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        k = len(self.objectives) if self.objectives is not None else None
        object.__setattr__(self, "weights", validate_weights(self.weights, k, name="estimated weights"))

    @property
    def num_objectives(self) -> int:
        return self.weights.shape[0]

    def as_dict(self) -> dict[str, float]:
        """{objective name: weight} (needs ``objectives``)."""
        if self.objectives is None:
            raise ValueError("this estimate carries no objective names")
        return dict(zip(self.objectives, self.weights.tolist()))


@runtime_checkable
class WeightLearner(Protocol):
    """Anything that maps user-interaction data to a :class:`WeightEstimate`."""

    def fit(self, data) -> WeightEstimate:  # pragma: no cover - protocol
        ...
