"""Bayesian posterior over Δ_K for the comparison learners (beyond the paper).

The paper's estimators are maximum-likelihood; with few or separable labels the MLE of a
Bradley–Terry model on Δ_K sits on a vertex (hence Table 3's GGI = 0.800 for every pairwise
row). Here the posterior p(w | data) ∝ Dirichlet(w; α₀) · L(w) · 1[w ∈ C] is sampled instead, and
its mean – always inside Δ_K – is offered as the estimate, with its std/covariance as uncertainty.

Sampler: sequential Monte Carlo with likelihood tempering. Particles start from the prior (or,
with half-space constraints C, uniformly on Δ_K ∩ C by hit-and-run, the Dirichlet density then
being folded into the tempered target); the temperature λ rises 0 → 1 in steps chosen so the
effective sample size of the incremental weights stays at ``ess_fraction`` of the particles;
after each step particles are resampled (systematic) and moved by random-walk Metropolis in the
simplex's tangent space (Gaussian steps with 1ᵀd = 0, scaled to the particle covariance,
proposals leaving Δ_K ∩ C rejected). This is an importance-sampling scheme from the Dirichlet
prior that stays accurate when the posterior is far narrower than the prior.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.special import gammaln, logsumexp

from pbrl.preferences.constraints import ConstraintSet


@dataclass(frozen=True)
class PosteriorSamples:
    """Equally weighted posterior draws (S, K) and summaries."""

    samples: np.ndarray
    log_evidence: float
    num_stages: int
    acceptance_rate: float
    info: dict = field(default_factory=dict)

    @property
    def mean(self) -> np.ndarray:
        m = self.samples.mean(axis=0)
        return m / m.sum()

    @property
    def std(self) -> np.ndarray:
        return self.samples.std(axis=0)

    @property
    def covariance(self) -> np.ndarray:
        return np.cov(self.samples, rowvar=False)


def dirichlet_log_density(w: np.ndarray, concentration: np.ndarray) -> np.ndarray:
    """log Dirichlet(w; α) for rows of w (−inf outside the open simplex where α < 1 would blow up)."""
    a = np.asarray(concentration, dtype=np.float64)
    with np.errstate(divide="ignore"):
        logw = np.log(np.clip(w, 0.0, None))
    terms = np.where(a == 1.0, 0.0, (a - 1.0) * logw)
    return terms.sum(axis=-1) + gammaln(a.sum()) - gammaln(a).sum()


def _systematic_resample(log_w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    w = np.exp(log_w - logsumexp(log_w))
    n = w.shape[0]
    positions = (rng.random() + np.arange(n)) / n
    idx = np.searchsorted(np.cumsum(w), positions)
    return np.minimum(idx, n - 1)


def _ess(log_w: np.ndarray) -> float:
    w = np.exp(log_w - logsumexp(log_w))
    return float(1.0 / np.sum(w**2))


def sample_posterior(
    log_likelihood: Callable[[np.ndarray], np.ndarray],
    num_objectives: int,
    *,
    prior_concentration=1.0,
    constraints: ConstraintSet | None = None,
    num_particles: int = 2000,
    ess_fraction: float = 0.5,
    mh_steps: int = 4,
    rng: np.random.Generator | int | None = None,
    max_stages: int = 200,
) -> PosteriorSamples:
    """Sample p(w | data) ∝ Dir(w; α₀) L(w) 1_C(w) on Δ_K by tempered SMC (see module docstring).

    ``log_likelihood`` maps weights (S, K) to log L (S,). Returns equally weighted particles.
    """
    rng = np.random.default_rng(rng)
    k = num_objectives
    alpha0 = np.broadcast_to(np.asarray(prior_concentration, dtype=np.float64), (k,)).copy()
    if np.any(alpha0 <= 0) or not np.all(np.isfinite(alpha0)):
        raise ValueError("the Dirichlet prior's concentration must be positive and finite")
    constrained = constraints is not None and len(constraints) > 0
    if constrained:
        if not constraints.is_feasible():
            raise ValueError("the constraint set is empty: the posterior has no support")
        x = constraints.sample_uniform(num_particles, rng)

        # start uniform on C: the prior density enters the tempered target
        def log_target(w):
            return log_likelihood(w) + dirichlet_log_density(w, alpha0)
    else:
        x = rng.dirichlet(alpha0, size=num_particles)
        log_target = log_likelihood

    def log_base(w):
        """log density of the starting distribution q0 (prior, or uniform on C)."""
        if constrained or np.all(alpha0 == 1.0):
            return np.zeros(w.shape[0])
        return dirichlet_log_density(w, alpha0)

    def inside(w):
        ok = np.all(w >= 0.0, axis=-1)
        if constrained:
            ok &= constraints.contains(w)
        return ok

    ll = np.asarray(log_target(x), dtype=np.float64)
    lam, log_z, stages, accepted, proposed = 0.0, 0.0, 0, 0, 0
    while lam < 1.0 and stages < max_stages:
        stages += 1
        finite = np.isfinite(ll)
        ll_safe = np.where(finite, ll, -np.inf)
        # largest step Δλ keeping ESS ≥ ess_fraction · S (bisection)
        lo, hi = 0.0, 1.0 - lam
        if _ess(hi * ll_safe) >= ess_fraction * num_particles:
            step = hi
        else:
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                if _ess(mid * ll_safe) >= ess_fraction * num_particles:
                    lo = mid
                else:
                    hi = mid
            step = max(lo, 1e-6)
        log_inc = step * ll_safe
        log_z += float(logsumexp(log_inc) - np.log(num_particles))
        lam = min(1.0, lam + step)
        idx = _systematic_resample(log_inc, rng)
        x, ll = x[idx], ll[idx]
        # random-walk Metropolis moves on π_λ ∝ q0 · exp(λ ll)
        cov = np.cov(x, rowvar=False) + 1e-10 * np.eye(k)
        scale = 2.38 / np.sqrt(max(k - 1, 1))
        chol = np.linalg.cholesky(cov)
        for _ in range(mh_steps):
            d = rng.standard_normal((num_particles, k)) @ chol.T * scale
            d -= d.mean(axis=1, keepdims=True)
            prop = x + d
            ok = inside(prop)
            ll_prop = np.full(num_particles, -np.inf)
            if np.any(ok):
                ll_prop[ok] = log_target(prop[ok])
            with np.errstate(invalid="ignore"):
                log_ratio = lam * (ll_prop - ll) + np.where(
                    ok, log_base(np.where(ok[:, None], prop, x)) - log_base(x), 0.0
                )
            acc = ok & (np.log(rng.random(num_particles)) < log_ratio)
            x = np.where(acc[:, None], prop, x)
            ll = np.where(acc, ll_prop, ll)
            accepted += int(acc.sum())
            proposed += num_particles
            if acc.mean() < 0.15:
                scale *= 0.6
            elif acc.mean() > 0.5:
                scale *= 1.3
    x = np.clip(x, 0.0, None)
    x /= x.sum(axis=1, keepdims=True)
    return PosteriorSamples(
        samples=x,
        log_evidence=log_z,
        num_stages=stages,
        acceptance_rate=accepted / max(proposed, 1),
        info={"constrained": constrained, "num_particles": num_particles},
    )
