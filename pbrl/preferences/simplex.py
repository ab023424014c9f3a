"""The probability simplex Δ_K on which reward weights live.

A reward-weight vector is w ∈ Δ_K = {w ∈ R^K_+ : ||w||_1 = 1} (paper Sec. 3.2). Every learner in
this package returns a point of Δ_K; this module holds the three operations they share:

* :func:`validate_weights` – reject a vector that is not a valid weight vector, naming the problem
  (the policy's own check, :func:`pbrl.modules.simplex.check_reward_weights`, with its tolerance
  ``SIMPLEX_ATOL``);
* :func:`project_to_simplex` – Euclidean projection of any real vector onto Δ_K;
* :func:`sample_dirichlet` – draws from Dirichlet(α) (α = 1 is the uniform law on Δ_K that the
  policy is trained with, and the prior of the Bayesian learners).
"""

from __future__ import annotations

import numpy as np
import torch

from pbrl.modules.simplex import check_reward_weights


def validate_weights(weights, num_objectives: int | None = None, *, name: str = "weights") -> np.ndarray:
    """``weights`` (one vector) as a float64 array, once :func:`~pbrl.modules.simplex.check_reward_weights`
    found it on Δ_K (finite, non-negative, the expected K, summing to 1 within ``SIMPLEX_ATOL``).
    Raises ``ValueError`` naming the problem, also for anything but a 1-D vector."""
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector of K weights, got an array of shape {w.shape}")
    check_reward_weights(torch.from_numpy(w), num_objectives, name=name)
    return w


def project_to_simplex(v) -> np.ndarray:
    """Euclidean projection of ``v`` (shape (..., K)) onto Δ_K.

    Solves min_w ||w − v||² s.t. w ≥ 0, Σw = 1 by the sort-and-threshold rule: the solution is
    w = max(v − θ, 0) with θ the unique threshold making the result sum to 1 (found from the sorted
    entries in O(K log K)). Works row-wise on batches.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1] == 0:
        raise ValueError("cannot project an empty vector onto the simplex")
    if not np.all(np.isfinite(v)):
        raise ValueError("cannot project a vector with non-finite values (NaN or inf) onto the simplex")
    squeeze = v.ndim == 1
    x = np.atleast_2d(v)
    k = x.shape[-1]
    u = -np.sort(-x, axis=-1)  # descending
    css = np.cumsum(u, axis=-1) - 1.0
    idx = np.arange(1, k + 1)
    cond = u - css / idx > 0
    rho = k - 1 - np.argmax(cond[..., ::-1], axis=-1)  # last index where cond holds
    theta = css[np.arange(x.shape[0]), rho] / (rho + 1)
    w = np.maximum(x - theta[:, None], 0.0)
    w /= w.sum(axis=-1, keepdims=True)  # remove rounding drift
    return w[0] if squeeze else w


def sample_dirichlet(
    num_objectives: int, size: int | None = None, *, concentration=1.0, rng: np.random.Generator | int | None = None
) -> np.ndarray:
    """Draw weight vectors from Dirichlet(concentration) on Δ_K.

    ``concentration`` is a scalar (symmetric) or a length-K vector. ``concentration = 1`` is the
    uniform distribution on the simplex used to train the promptable policy (paper Sec. 3.2).
    Returns shape (K,) when ``size`` is None, else (size, K).
    """
    if num_objectives < 1:
        raise ValueError(f"num_objectives must be ≥ 1, got {num_objectives}")
    rng = np.random.default_rng(rng)
    alpha = np.broadcast_to(np.asarray(concentration, dtype=np.float64), (num_objectives,))
    if not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
        raise ValueError(f"Dirichlet concentration must be finite and positive, got {alpha.tolist()}")
    return rng.dirichlet(alpha, size=size)


def uniform_weights(num_objectives: int) -> np.ndarray:
    """The uniform weight vector [1/K, …, 1/K] (the centre of Δ_K)."""
    return np.full(num_objectives, 1.0 / num_objectives)
