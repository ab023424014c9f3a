"""Synthetic per-trajectory sub-reward vectors r(τ) for testing and benchmarking the learners.

Until the simulator and a trained policy produce real rollouts, the learners are exercised on
vectors from this generative model of "one trajectory of the promptable policy prompted with w".

The achievable expected returns form an ellipsoid E = {c + A^{1/2}u : ||u|| ≤ 1} in R^K, and the
promptable policy is taken to be Pareto-optimal for its prompt: it reaches the point of E with
the largest w-weighted return, the support point

    E[r(τ) | w] = c + A w / √(wᵀ A w),

to which execution noise is added: r(τ) = E[r | w] + ε. This has the properties the paper's
policy shows and the learners rely on:

* the return of objective k grows with its weight w_k (∂r_k/∂w_k ≥ 0 since the Jacobian
  (A − A w wᵀA / wᵀAw)/√(wᵀAw) is positive semi-definite): prioritising an objective raises it;
* a user with weights w* prefers, in expectation, trajectories prompted with weights close to w*
  (w*ᵀ E[r | w] ≤ w*ᵀ E[r | w*], Cauchy–Schwarz in the A-metric) – so preferences reveal w*;
* trade-offs: A = D C D, D the spread of each objective across prompts, C a correlation matrix
  whose signs are the paper's observed conflicts (efficiency vs exploration, safety vs house
  exploration; time and path efficiency, house and object exploration aligned; Fig. 3a, Supp. C.2).

Noise: ε = σ ⊙ (√(1 − ρ²) z + ρ s f), per-objective scale σ and a shared "long episode" factor f
(loading s: a longer episode loses time efficiency and safety, gains house and object
exploration), z, f standard normal. The centre c is set so that the uniform prompt's expected
return is ``uniform_return`` (for ObjectNav the paper's uniform row of Table S1, rounded:
time −1.8, path 1.2, house 3.4, object 2.1, safety −3.2). Spreads, correlations and noise levels
are ours, of the order of Tables 1 and S1's differences between prioritisations: a plausible
stand-in, not data – the benchmark output built on it says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OBJECTNAV_OBJECTIVES = ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
FLEENAV_OBJECTIVES = ("time_efficiency", "house_exploration", "safety")


@dataclass(frozen=True)
class SyntheticSubRewardModel:
    """Pareto-support generative model of summed sub-rewards (see module docstring)."""

    objectives: tuple[str, ...]
    uniform_return: np.ndarray  # E[r | w = uniform], (K,)
    spread: np.ndarray  # D, (K,)
    correlation: np.ndarray  # C, (K, K), positive definite
    noise_scale: np.ndarray  # σ, (K,)
    shared_loading: np.ndarray  # s, (K,)
    shared_correlation: float = 0.5

    def __post_init__(self):
        k = len(self.objectives)
        for name, shape in (
            ("uniform_return", (k,)),
            ("spread", (k,)),
            ("correlation", (k, k)),
            ("noise_scale", (k,)),
            ("shared_loading", (k,)),
        ):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        c = self.correlation
        if not np.allclose(c, c.T) or np.linalg.eigvalsh(c).min() <= 0:
            raise ValueError("correlation must be symmetric positive definite")
        if np.any(self.spread <= 0) or np.any(self.noise_scale < 0):
            raise ValueError("spread must be positive and noise_scale non-negative")
        if not 0 <= self.shared_correlation < 1:
            raise ValueError("shared_correlation must lie in [0, 1)")

    @property
    def num_objectives(self) -> int:
        return len(self.objectives)

    @property
    def shape_matrix(self) -> np.ndarray:
        """A = D C D."""
        return self.spread[:, None] * self.correlation * self.spread[None, :]

    def _support(self, w: np.ndarray) -> np.ndarray:
        a = self.shape_matrix
        aw = w @ a
        return aw / np.sqrt(np.sum(aw * w, axis=-1, keepdims=True))

    def expected(self, weights) -> np.ndarray:
        """E[r(τ) | w] for weights (..., K) (non-negative, not all zero)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape[-1] != self.num_objectives:
            raise ValueError(f"weights have K={w.shape[-1]}, the model has K={self.num_objectives}")
        if np.any(w < 0) or np.any(w.sum(axis=-1) <= 0):
            raise ValueError("prompt weights must be non-negative and not all zero")
        u = np.full(self.num_objectives, 1.0 / self.num_objectives)
        return self.uniform_return - self._support(u) + self._support(w)

    def sample(self, weights, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """One rollout's r(τ) per row of ``weights`` (..., K)."""
        rng = np.random.default_rng(rng)
        mu = self.expected(weights)
        z = rng.standard_normal(mu.shape)
        f = rng.standard_normal(mu.shape[:-1] + (1,))
        rho = self.shared_correlation
        return mu + self.noise_scale * (np.sqrt(1 - rho**2) * z + rho * self.shared_loading * f)


def objectnav_model() -> SyntheticSubRewardModel:
    """ObjectNav preset (K = 5: time, path, house exploration, object exploration, safety)."""
    correlation = np.array(
        [
            [1.0, 0.5, -0.6, -0.4, 0.0],  # time efficiency
            [0.5, 1.0, -0.6, -0.3, -0.1],  # path efficiency
            [-0.6, -0.6, 1.0, 0.5, -0.4],  # house exploration
            [-0.4, -0.3, 0.5, 1.0, -0.2],  # object exploration
            [0.0, -0.1, -0.4, -0.2, 1.0],
        ]
    )  # safety
    spread = np.array([1.5, 1.2, 3.0, 2.0, 3.5])
    return SyntheticSubRewardModel(
        objectives=OBJECTNAV_OBJECTIVES,
        uniform_return=np.array([-1.8, 1.2, 3.4, 2.1, -3.2]),
        spread=spread,
        correlation=correlation,
        noise_scale=0.4 * spread,
        shared_loading=np.array([-1.0, 0.0, 1.0, 1.0, -1.0]),
    )


def fleenav_model() -> SyntheticSubRewardModel:
    """FleeNav preset (K = 3: time efficiency, house exploration, safety)."""
    correlation = np.array([[1.0, -0.6, 0.0], [-0.6, 1.0, -0.4], [0.0, -0.4, 1.0]])
    spread = np.array([0.6, 2.0, 2.5])
    return SyntheticSubRewardModel(
        objectives=FLEENAV_OBJECTIVES,
        uniform_return=np.array([-0.6, 2.0, -1.5]),
        spread=spread,
        correlation=correlation,
        noise_scale=0.4 * spread,
        shared_loading=np.array([-1.0, 1.0, -1.0]),
    )
