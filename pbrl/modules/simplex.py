"""The reward-weight simplex Δ_K = {w ∈ R_+^K : ||w||_1 = 1} (paper Sec. 3.2).

Every reward-weight vector that enters the system — drawn by the environment transform, fixed by a
user or a config, fed to a weight encoder, or estimated by a weight learner — must lie on Δ_K.
:func:`check_reward_weights` is the one place that says what "valid" means (:func:`validate_weights`
is it for one numpy vector), so every part rejects the same inputs with the same messages.

The numpy operations every layer shares (recording, the weight learners, the web interface) live
here, at the bottom of the package order, too: :func:`validate_weights`, :func:`project_to_simplex`
(Euclidean projection onto Δ_K), :func:`sample_dirichlet` (Dirichlet(α); α = 1 is the uniform law on
Δ_K the policy is trained with, and the prior of the Bayesian learners), :func:`uniform_weights`.
"""

from __future__ import annotations

import numpy as np
import torch

#: Tolerance on |sum(w) - 1|, the one used everywhere. Weights reach the check as float32 tensors (the
#: env transform, the policy input) whose normalisation of K <= 16 terms is off by up to ~1e-6, and as
#: numbers people type with four or five decimals; 1e-6 would reject the first now and then and the
#: second often. A real mistake (a weight left out, weights over another K) is off by far more than 1e-4.
SIMPLEX_ATOL = 1e-4


def _is_vmapped(tensor: torch.Tensor) -> bool:
    """Whether ``tensor`` is a functorch batched tensor (inside ``torch.vmap``)."""
    is_batched = getattr(torch._C._functorch, "is_batchedtensor", None)
    return bool(is_batched(tensor)) if is_batched is not None else False


def check_reward_weights(
    weights: torch.Tensor,
    num_objectives: int | None = None,
    *,
    name: str = "reward_weights",
) -> torch.Tensor:
    """Raise ``ValueError`` naming the problem unless every row of ``weights`` lies on Δ_K.

    ``weights`` has shape ``[..., K]``. Checks, in order: floating dtype, K matches
    ``num_objectives`` (when given), finite (no NaN/inf), non-negative, sums to 1 within :data:`SIMPLEX_ATOL`.
    Returns ``weights`` unchanged so the call can be used inline. Inside ``torch.vmap`` only the
    dtype and shape checks run.
    """
    if not isinstance(weights, torch.Tensor):
        weights = torch.as_tensor(weights)
    if not weights.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got dtype {weights.dtype}")
    if weights.ndim == 0:
        raise ValueError(f"{name} must have shape [..., K], got a scalar")
    k = weights.shape[-1]
    if num_objectives is not None and k != num_objectives:
        raise ValueError(
            f"{name} has the wrong number of objectives: expected K={num_objectives}, "
            f"got K={k} (shape {tuple(weights.shape)})"
        )
    if k == 0:
        raise ValueError(f"{name} is empty: it needs at least one objective (K >= 1)")
    if weights.numel() == 0 or _is_vmapped(weights):
        # Under vmap (e.g. TorchRL's GAE evaluating the critic on t and t+1) value-dependent
        # checks are impossible; shapes were checked above and the data came from the env.
        return weights
    finite = torch.isfinite(weights)
    if not bool(finite.all()):
        bad = weights[~finite][0].item()
        raise ValueError(f"{name} must be finite, found {bad} (non-finite: NaN or inf)")
    if bool((weights < 0).any()):
        raise ValueError(f"{name} must be non-negative (on the simplex Δ_K), found minimum {weights.min().item():.6g}")
    sums = weights.sum(-1)
    err = (sums - 1).abs()
    if bool((err > SIMPLEX_ATOL).any()):
        worst = sums.reshape(-1)[err.reshape(-1).argmax()].item()
        raise ValueError(
            f"{name} must sum to 1 (on the simplex Δ_K), found a sum of {worst:.6g} (tolerance {SIMPLEX_ATOL:g})"
        )
    return weights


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
