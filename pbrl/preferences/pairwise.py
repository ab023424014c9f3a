"""Pairwise trajectory comparison (paper Sec. 3.3, "Pairwise Trajectory Comparison").

The user sees N pairs (τ_i1, τ_i2) and says which one fits their preference better, or skips an
indistinguishable pair. With the Bradley–Terry model P(τ1 ≻ τ2; w) = σ(wᵀ(r(τ1) − r(τ2))) the
paper's estimate is

    ŵ = argmax_{w ∈ Δ_K} Σ_i log P(y_i | τ_i1, τ_i2; w)           (``estimator="mle"``),

skipped queries contributing nothing. Beyond the paper, ``estimator="posterior_mean"`` returns
the mean of p(w | S) under a Dirichlet prior (see :mod:`pbrl.preferences.posterior`), which is
not pushed onto a vertex of Δ_K when the labels are few or separable.

Queries: :class:`PairwiseQueryGenerator` draws the two weights at which the policy is rolled out
(uniformly on Δ_K, like training), or – actively – picks from a pool of candidate rollouts the
pair whose label is most informative about w (:func:`pbrl.preferences.active.select_pairwise_query`).
"""

from __future__ import annotations

import numpy as np

from pbrl.preferences.bradley_terry import pairwise_log_likelihood, signed_pairwise_differences
from pbrl.preferences.comparisons import PairwiseComparisons
from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.posterior import sample_posterior
from pbrl.preferences.simplex_mle import maximize_on_simplex

ESTIMATORS = ("mle", "posterior_mean")


def _check_estimator(estimator: str) -> str:
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; choose one of {ESTIMATORS}")
    return estimator


class PairwiseLearner:
    """Bradley–Terry reward-weight learner from pairwise comparisons.

    ``rationality`` is the β the likelihood assumes (the paper: 1). ``prior_concentration`` and
    ``num_particles`` configure the posterior (``estimator="posterior_mean"``); the posterior
    std/covariance/samples are attached to the estimate whenever the posterior is computed
    (``with_posterior=True`` adds them to an MLE estimate too). The default is the posterior mean;
    ``estimator="mle"`` is the paper's estimate.
    """

    def __init__(
        self,
        *,
        estimator: str = "posterior_mean",
        rationality: float = 1.0,
        prior_concentration=1.0,
        num_particles: int = 2000,
        with_posterior: bool = False,
        num_starts: int = 1,
        seed: int | None = 0,
    ):
        if not np.isfinite(rationality) or rationality <= 0:
            raise ValueError(f"rationality β must be positive and finite, got {rationality}")
        self.estimator = _check_estimator(estimator)
        self.rationality = float(rationality)
        self.prior_concentration = prior_concentration
        self.num_particles = num_particles
        self.with_posterior = with_posterior
        self.num_starts = num_starts
        self.seed = seed

    def fit(self, data: PairwiseComparisons) -> WeightEstimate:
        if not isinstance(data, PairwiseComparisons):
            raise TypeError(f"PairwiseLearner.fit expects PairwiseComparisons, got {type(data).__name__}")
        if len(data) == 0:
            raise ValueError("empty dataset: pairwise weight inference needs at least one comparison")
        if data.num_labelled == 0:
            raise ValueError(f"all {len(data)} pairwise queries were skipped: no label to learn from")
        k = data.num_objectives
        d = signed_pairwise_differences(data)
        beta = self.rationality
        rng = np.random.default_rng(self.seed)

        def ll_torch(w):
            return pairwise_log_likelihood(w, d, beta)

        def ll_numpy(w):
            return pairwise_log_likelihood(w, d, beta).numpy()

        post = None
        if self.estimator == "posterior_mean" or self.with_posterior:
            post = sample_posterior(
                ll_numpy, k, prior_concentration=self.prior_concentration, num_particles=self.num_particles, rng=rng
            )
        if self.estimator == "mle":
            w, ll = maximize_on_simplex(ll_torch, k, num_starts=self.num_starts, rng=rng)
        else:
            w = post.mean
            ll = float(ll_numpy(w)[0])
        return WeightEstimate(
            weights=w,
            method=self.estimator,
            log_likelihood=ll,
            std=None if post is None else post.std,
            covariance=None if post is None else post.covariance,
            samples=None if post is None else post.samples,
            num_queries=len(data),
            num_skipped=len(data) - data.num_labelled,
            objectives=data.objectives,
            info={} if post is None else {"smc_stages": post.num_stages, "mh_acceptance": post.acceptance_rate},
        )


class PairwiseQueryGenerator:
    """Where to roll out the policy for the next pairwise query.

    :meth:`propose` – two weights uniform on Δ_K (random queries). :meth:`candidate_weights` – a
    pool of weights for active selection: the caller rolls out one trajectory per weight and
    passes their sub-rewards with posterior samples to
    :func:`pbrl.preferences.active.select_pairwise_query`.
    """

    def __init__(self, num_objectives: int, *, concentration: float = 1.0, seed: int | None = None):
        if num_objectives < 2:
            raise ValueError("pairwise queries need K ≥ 2 objectives")
        self.num_objectives = num_objectives
        self.concentration = concentration
        self.rng = np.random.default_rng(seed)

    def propose(self) -> tuple[np.ndarray, np.ndarray]:
        w = self.rng.dirichlet(np.full(self.num_objectives, self.concentration), size=2)
        return w[0], w[1]

    def candidate_weights(self, pool_size: int) -> np.ndarray:
        if pool_size < 2:
            raise ValueError("a candidate pool needs at least two weights")
        return self.rng.dirichlet(np.full(self.num_objectives, self.concentration), size=pool_size)
