"""The reward-weight simplex Δ_K = {w ∈ R_+^K : ||w||_1 = 1} (paper Sec. 3.2).

Every reward-weight vector that enters the system — drawn by the environment transform, fixed by a
user or a config, fed to a weight encoder, or estimated by a weight learner — must lie on Δ_K.
:func:`check_reward_weights` is the one place that says what "valid" means (the weight learners'
:func:`pbrl.preferences.simplex.validate_weights` is it for one numpy vector), so every part rejects
the same inputs with the same messages.
"""

from __future__ import annotations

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
